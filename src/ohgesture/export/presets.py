"""Rig naming conventions: one table from the SMPL-X joints (our canonical names) to each convention's.

Presets: Mixamo (``mixamorig:Hips``), VRM 1.0 humanoid bones (``hips``, ``leftUpperArm``), SMPL-X / BEAT2
(the canonical names themselves), BEAT (``RArm1``, ``RHandM1``), ZEGGS (``RightForeArm``) and Bandai Namco
(``UpperArm_R``). Each preset is also a stand-in rig: the neutral SMPL-X T-pose body of
:mod:`ohgesture.motion.smplx` under the preset's names (metres, or centimetres for the mocap corpora).
"""

from __future__ import annotations

from ohgesture.motion.smplx import SMPLX_JOINT_NAMES

PRESETS = ("mixamo", "vrm", "smplx", "beat", "zeggs", "bandai")
PRESET_UNITS = {"mixamo": 0.01, "vrm": 1.0, "smplx": 1.0, "beat": 0.01, "zeggs": 0.01, "bandai": 0.01}
"""Metres per unit of each preset's stand-in rig: Mixamo's FBX rigs and the corpora are in centimetres."""
MIXAMO_PREFIX = "mixamorig:"

# Canonical -> name per convention, in the order of PRESETS minus smplx: (mixamo, vrm, beat, zeggs, bandai).
_CENTRE = {
    "pelvis": ("Hips", "hips", "Hips", "Hips", "Hips"),
    "spine1": ("Spine", "spine", "Spine", "Spine", "Spine"),
    "spine2": ("Spine1", "chest", "Spine1", "Spine1", None),
    "spine3": ("Spine2", "upperChest", "Spine3", "Spine3", "Chest"),
    "neck": ("Neck", "neck", "Neck", "Neck", "Neck"),
    "head": ("Head", "head", "Head", "Head", "Head"),
    "jaw": (None, "jaw", None, None, None),
}
# Sided joints: {Side} Left/Right, {side} left/right, {S} L/R.
_SIDED = {
    "collar": ("{Side}Shoulder", "{side}Shoulder", "{S}Shoulder", "{Side}Shoulder", "Shoulder_{S}"),
    "shoulder": ("{Side}Arm", "{side}UpperArm", "{S}Arm", "{Side}Arm", "UpperArm_{S}"),
    "elbow": ("{Side}ForeArm", "{side}LowerArm", "{S}Arm1", "{Side}ForeArm", "LowerArm_{S}"),
    "wrist": ("{Side}Hand", "{side}Hand", "{S}Hand", "{Side}Hand", "Hand_{S}"),
    "hip": ("{Side}UpLeg", "{side}UpperLeg", "{S}UpLeg", "{Side}UpLeg", "UpperLeg_{S}"),
    "knee": ("{Side}Leg", "{side}LowerLeg", "{S}Leg", "{Side}Leg", "LowerLeg_{S}"),
    "ankle": ("{Side}Foot", "{side}Foot", "{S}Foot", "{Side}Foot", "Foot_{S}"),
    "foot": ("{Side}ToeBase", "{side}Toes", "{S}ToeBase", "{Side}ToeBase", "Toes_{S}"),
    "eye_smplhf": (None, "{side}Eye", None, None, None),
}
# Fingers: SMPL-X finger -> (Mixamo/ZEGGS word, VRM word, BEAT letter); knuckle k = 1, 2, 3 from the hand.
_FINGERS = {"thumb": ("Thumb", "Thumb", "T"), "index": ("Index", "Index", "I"),
            "middle": ("Middle", "Middle", "M"), "ring": ("Ring", "Ring", "R"),
            "pinky": ("Pinky", "Little", "P")}
_VRM_KNUCKLES = {"thumb": ("Metacarpal", "Proximal", "Distal")}
_VRM_DEFAULT_KNUCKLES = ("Proximal", "Intermediate", "Distal")


def _table() -> dict[str, dict[str, str]]:
    """preset -> {canonical SMPL-X name: the preset's joint name}."""
    others = ("mixamo", "vrm", "beat", "zeggs", "bandai")
    table: dict[str, dict[str, str]] = {preset: {} for preset in PRESETS}
    table["smplx"] = {name: name for name in SMPLX_JOINT_NAMES}
    for canonical, names in _CENTRE.items():
        for preset, name in zip(others, names, strict=True):
            if name is not None:
                table[preset][canonical] = name
    for side, upper, letter in (("left", "Left", "L"), ("right", "Right", "R")):
        for joint, names in _SIDED.items():
            for preset, name in zip(others, names, strict=True):
                if name is not None:
                    table[preset][f"{side}_{joint}"] = name.format(side=side, Side=upper, S=letter)
        for finger, (word, vrm_word, beat_letter) in _FINGERS.items():
            knuckles = _VRM_KNUCKLES.get(finger, _VRM_DEFAULT_KNUCKLES)
            for k in (1, 2, 3):
                canonical = f"{side}_{finger}{k}"
                table["mixamo"][canonical] = table["zeggs"][canonical] = f"{upper}Hand{word}{k}"
                table["vrm"][canonical] = f"{side}{vrm_word}{knuckles[k - 1]}"
                table["beat"][canonical] = f"{letter}Hand{beat_letter}{k}"
    table["mixamo"] = {canonical: MIXAMO_PREFIX + name for canonical, name in table["mixamo"].items()}
    return table


NAMES: dict[str, dict[str, str]] = _table()
"""preset -> {canonical SMPL-X joint name: the preset's joint name}."""

FINGER_JOINTS = frozenset(f"{side}_{finger}{k}" for side in ("left", "right") for finger in _FINGERS
                          for k in (1, 2, 3))
