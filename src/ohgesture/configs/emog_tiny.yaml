# EMoG, small enough to train in minutes on a laptop CPU (4 min on two cores).
# Its network predicts x0, not the paper's eps (docs/models.md): at this size and for these minutes an
# eps network's x0 estimates carry its errors times sqrt((1 - abar) / abar) (~157 at the noisiest step),
# its samples jitter and its strokes do not follow the speech; the same network predicting x0 learns the
# corpus's timing. emog_beat.yaml keeps eps (add model.emog.prediction=eps here to train the paper's).
model:
  name: emog
  emog:
    prediction: x0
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
  steps: 1200         # the timing of unseen speech shows from about here (600 did not do for eps)
  batch_size: 16
  lr: 1.0e-3
  warmup_steps: 50
  ema_decay: 0.99
  checkpoint_every: 200
  log_every: 10
