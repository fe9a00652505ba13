# OHGesture, small enough to train in minutes on a laptop CPU (the demo and the tests use it).
model:
  name: ohgesture
  ohgesture:
    latent: 128          # at 64 the timing of the strokes is still not learnt after 2000 steps
    layers: 2
    heads: 4
    ff: 256
    dropout: 0.0
    emotion_dim: 32
    seed_dim: 96
    audio_dim: 32
    text_dim: 32
data:
  clip_frames: 40
  stride: 5
  audio_features: [acoustic]
  text: false
diffusion:
  schedule: cosine
  steps: 1000
train:
  steps: 1000           # beats land on the stressed onsets of unseen speech from about here
  batch_size: 32
  lr: 1.0e-3
  warmup_steps: 50
  ema_decay: 0.99
  checkpoint_every: 200
  log_every: 10
