"""``ohgesture generate``: gestures for a speech recording, written as BVH (and NPZ, MP4)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ohgesture.atomic import atomic_path
from ohgesture.cli.options import COUNT, FINITE, FRACTION, NATURAL, POSITIVE
from ohgesture.cli.outputs import claim_outputs, progress_bar
from ohgesture.generation_options import (
    DEFAULT_PRECISION,
    DEFAULT_SAMPLER,
    DEFAULT_SCHEDULE,
    DEFAULT_SPACING,
    DEFAULT_STEPS,
    PRECISIONS,
    SAMPLERS,
    SCHEDULES,
    SPACINGS,
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "generate", help="generate gestures for a speech recording",
        description="Generate gestures for speech of any length with a trained checkpoint, in a chosen "
                    "emotion, and write them as BVH on the checkpoint's skeleton.")
    parser.add_argument("--checkpoint", type=Path, required=True, help="checkpoint directory")
    parser.add_argument("--audio", type=Path, required=True, help="speech (WAV, FLAC, OGG, MP3)")
    text = parser.add_mutually_exclusive_group()
    text.add_argument("--transcript", type=Path, help="TextGrid, JSON, TSV or plain text transcript")
    text.add_argument("--asr", action="store_true", help="transcribe the speech offline (Whisper tiny.en)")
    parser.add_argument("--emotion", help="emotion name (EMoG: default read from the audio)")
    parser.add_argument("--speaker", help="speaker of the training data, by name or id (`ohgesture info "
                                          "CHECKPOINT` lists them; default: the null speaker)")
    parser.add_argument("--emotion-to", help="second emotion to interpolate towards")
    parser.add_argument("--mix", type=FRACTION, help="1 = --emotion, 0 = --emotion-to")
    parser.add_argument("--guidance", type=FINITE, default=1.0, help="classifier-free guidance gamma")
    parser.add_argument("--sampler", choices=SAMPLERS, default=DEFAULT_SAMPLER,
                        help="dpmpp: DPM-Solver++(2M); ddim; ddpm (stochastic)")
    parser.add_argument("--steps", type=COUNT, default=DEFAULT_STEPS,
                        help="sampling steps (DDPM: 1000 = full chain)")
    parser.add_argument("--spacing", choices=SPACINGS, default=DEFAULT_SPACING,
                        help="which trained steps they visit: sqrt (more at high noise, where the motion's "
                             "shape is decided), linear (evenly, as DDIM), or auto: sqrt for networks that "
                             "predict x0 (OHGesture), linear for eps ones (the paper's EMoG)")
    parser.add_argument("--schedule", choices=SCHEDULES, default=DEFAULT_SCHEDULE,
                        help="parallel: the clips denoised side by side, each tied to the estimates of the "
                             "ones before (faster); sequential: one after another, as a live stream does")
    parser.add_argument("--precision", choices=PRECISIONS, default=DEFAULT_PRECISION,
                        help="bfloat16: the network in bfloat16 (OHGesture under autocast, EMoG with "
                             "its trunk's weights in bfloat16); auto: bfloat16 where it was measured "
                             "faster (batches of 4 clips or more on a CPU with AMX), else float32")
    parser.add_argument("--seed-bvh", type=Path, help="BVH whose last frames lead into the gestures")
    parser.add_argument("--edit-joints", help="joints or groups to regenerate (left_hand, right_hand, "
                                              "hands, arms, or joint names), comma-separated")
    parser.add_argument("--reference", type=Path, help="BVH to edit: the other joints are kept")
    parser.add_argument("--seed", type=NATURAL, default=0, help="random seed (same seed, same motion)")
    parser.add_argument("--smooth", type=POSITIVE, metavar="HZ",
                        help="zero-phase low-pass of the rotations at this cut-off (default: off)")
    parser.add_argument("--out", type=Path, required=True,
                        help="output motion: .bvh, .glb (glTF with a mannequin) or .fbx (through Blender)")
    parser.add_argument("--rig", metavar="PRESET|RIG", help="retarget onto a rig file (BVH, GLB) or a preset "
                                                           "(mixamo, vrm, smplx, beat, zeggs, bandai)")
    parser.add_argument("--npz", type=Path, help="also write features and joint positions as NPZ")
    parser.add_argument("--video", type=Path, help="also render an MP4 with the speech")
    parser.add_argument("--force", action="store_true", help="replace existing outputs")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ohgesture.export.formats import check_output, npz_bytes, write_motion
    from ohgesture.features.audio import load_audio

    check_output(args.out)
    rig = None if args.rig is None else _load_rig(args.rig)
    claim_outputs({"--out": args.out, "--npz": args.npz, "--video": args.video}, args.force,
                  inputs={"--audio": args.audio, "--transcript": args.transcript, "--seed-bvh": args.seed_bvh,
                          "--reference": args.reference})
    samples = load_audio(args.audio)
    prefetch = _prefetch(args.checkpoint, samples)  # the features, computed while torch loads

    from ohgesture.pipeline import GesturePipeline

    pipe = GesturePipeline.from_pretrained(args.checkpoint)
    edit = None if args.edit_joints is None else [name.strip() for name in args.edit_joints.split(",")]
    features = None if prefetch is None else prefetch.result()
    with progress_bar("generate", "clip") as progress:
        motion = pipe(samples, args.transcript, asr=args.asr, emotion=args.emotion, speaker=args.speaker,
                      emotion_to=args.emotion_to, mix=args.mix, guidance=args.guidance, steps=args.steps,
                      spacing=args.spacing, sampler=args.sampler, precision=args.precision, seed=args.seed,
                      seed_bvh=args.seed_bvh, edit_joints=edit, reference=args.reference, smooth=args.smooth,
                      schedule=args.schedule, features=features, progress=progress)
    if rig is not None:
        from ohgesture.export.retarget import retarget

        motion = retarget(motion, rig)
    write_motion(motion, args.out)
    if args.npz is not None:
        with atomic_path(args.npz) as temporary:
            temporary.write_bytes(npz_bytes(motion))
    if args.video is not None:
        from ohgesture.render.video import render_video

        render_video(motion, args.video, audio=args.audio, caption=args.emotion)
    print(f"wrote {args.out} ({motion.num_frames} frames at {motion.fps:g} fps, {motion.duration:.2f} s)")
    return 0


def _load_rig(rig: str):
    from ohgesture.export.retarget import load_rig  # imports torch: only when a rig is asked for

    return load_rig(rig)


def _prefetch(checkpoint: Path, samples):
    """A child process computing the speech features while this one imports torch
    (:mod:`ohgesture.features.prefetch`), where that can gain; None where not, or where the checkpoint
    cannot be read (the pipeline then reports why)."""
    from ohgesture.checkpoint_files import CONFIG, read_config
    from ohgesture.errors import OhgestureError
    from ohgesture.features import prefetch

    if not prefetch.can_prefetch():  # checked first: reading the config costs nothing then
        return None
    try:
        record = read_config(checkpoint / CONFIG)
        return prefetch.start(record, samples) if "audio_features" in record else None
    except (OhgestureError, OSError):
        return None
