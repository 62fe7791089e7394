# Training of one (method, model, seed) run (movgrasp.models.lightning_module.TrainConfig).
max_epochs: 600          # full-batch epochs (= Adam steps); about 2-3 min for 27 x 140 steps on 2 CPU cores
lr: 0.001                # Adam learning rate (EIPL default)
weight_decay: 0.0
batch_size: 0            # sequences per step; 0 = full batch
gradient_clip_val: 0.0   # gradient-norm clip; 0 = off
joint_noise_std: 0.3     # Gaussian noise on joint inputs, normalised units (EIPL 0.1 drifts in closed loop; 0.3 holds home)
image_noise_std: 0.02    # Gaussian noise on images in [0, 1] (EIPL)
image_noise_bank: 256    # image noise drawn per frame and step from this many pre-drawn frames (speed); 0 = fresh each step
input_mixing: 0.5        # EIPL input_param p: joint input p*a_t + (1-p)*own previous prediction; 1 = sensor only
input_mixing_mode: blend # blend (weighted mean) | sample (a_t with probability p, else the prediction)
joint_input: measured    # measured | previous_command: what the model reads as a_t
norm_low: 0.0            # joints scaled per joint to [norm_low, norm_high], bounds from the training set
norm_high: 1.0
joint_loss_weight: 1.0
image_loss_weight: 0.1   # next-frame loss weight (EIPL 0.1); only when models.<name>.predict_image
key_step_weight: 0.0     # extra joint-loss weight of key steps (keyframe-focused imitation: 4 = weight 5); 0 = off (the paper)
key_step_quantile: 0.9   # key steps: second difference of the commands above this quantile (the top 10 %)
closing_weight: 0.0      # extra joint-loss weight of the steps around each sequence's gripper closing (4 = weight 5); 0 = off (the paper)
closing_window: [8, 2]   # those steps: this many before the closing, and after it
object_keypoint_weight: 0.0  # loss weight of keypoint 1's squared distance to the red pixels' centroid (keypoint encoder); 0 = off (the paper)
speed_change_loss: all    # speed-change sequences: all steps scored | seen (no chunk target past a change the window cannot see) | after_change (only steps that show the change)
speed_change_skip_steps: 0  # with after_change: also leave out this many steps after the first that shows the change
speed_change_carry: true   # with after_change: also score the steps after the sequence's closing (the carry home); false = not
val_dataset: test        # validation every epoch on <paths.datasets>/<val_dataset>.npz
num_workers: 0           # DataLoader workers, pinned (results differ between settings)
num_threads: 1           # torch CPU threads, pinned (bits differ between counts; 1 is fastest on a shared 2-core CPU); 0 = torch default
# Encoder pre-training (movgrasp.models.pretrain): the image encoder first learned as an
# autoencoder of the training frames (EIPL's two-stage CAE-RNN); steps 0 = end to end (the paper).
pretrain:
  steps: 0               # Adam steps of the autoencoder stage
  batch_size: 64         # frames per step
  lr: 0.001
  shift_px: 4            # random shift of each frame by up to this many pixels (DrQ-v2 / robomimic)
  motion_weight: 20.0    # extra squared-error weight of pixels that differ from the median frame (the object is ~1 % of the frame)
  motion_threshold: 0.1  # a pixel moves when |frame - median| summed over RGB in [0, 1] exceeds this
  freeze: false          # keep the pre-trained encoder fixed while the policy trains (CAE-RNN)
resume: true             # continue from <paths.models>/<run>/last.ckpt when present
checkpoint_every_n_epochs: 10  # last.ckpt every n epochs and at the end; best.ckpt chosen among the same epochs
snapshot_every_n_epochs: 0     # also keep epochs/epoch-<n>.ckpt every n epochs and at the end (a multiple of the above; 0 = at the end only):
                               # the saved epochs among which the validate stage chooses by closed loop
# Overrides for one method only. The 27 manual demonstrations hold 9x the unique frames of
# the 3 slow ones (3780 vs 420), so a full-batch step costs 9x as much (about 31 min per
# run here). Conventional runs instead take mini-batches of 3 sequences (about 420 frames
# per step, as proposed's full batch) for 67 epochs = 603 steps (proposed: 600): the same
# number of optimisation steps and the same frames encoded per step for both methods.
per_method:
  conventional:
    batch_size: 3
    max_epochs: 67
    snapshot_every_n_epochs: 0
