# EMoG, small enough to train in minutes on a laptop CPU.
model:
  name: emog
  emog:
    clip_frames: 34
    joint_dim: 32
    joint_layers: 1
    temporal_dim: 320    # >= joints x channels: eps of every channel leaves through this width
                         # (312 for the synthetic 52 x 6, 282 for BEAT; ZEGGS' 75 x 6 needs 456)
    temporal_layers: 1
    layers: 2
    heads: 4
    audio_dim: 32
    audio_window: 3      # each frame hears the speech within 3 frames (0.2 s) of its own
    ff_mult: 2
    dropout: 0.0
    lambda_rec: 0.1
data:
  clip_frames: 34
  stride: 5
  audio_features: [acoustic]
  text: false
diffusion:
  schedule: linear
  steps: 1000
train:
  steps: 600
  batch_size: 16
  lr: 1.0e-3
  warmup_steps: 50
  ema_decay: 0.99
  checkpoint_every: 200
  log_every: 10
