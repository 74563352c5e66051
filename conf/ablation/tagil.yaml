# TAGIL's comparison, on `dataset.*` (conf/dataset/atari_head.yaml: null root = synthetic), which
# reaches both studies:
#   gazebench ablate ablation=tagil dataset.root=<Atari-HEAD> dataset.game=<game>
# First the gaze nets (Table 1): AGIL's gaze net (gaze_model=agil: frame, flow and saliency branches
# averaged, KL only, as the TAGIL code's baseline) vs T-Gaze (gaze_model=tgaze), gaze IoU in TAGIL's
# definition (iou_tagil, the one its Table 1 reports) and ours (iou@0.3). A T-Gaze run fails in
# one line if its difficulty head calls fewer than a quarter of the true share of validation
# states hard (difficulty.min_predicted_hard_ratio: it has collapsed, and TAGIL on it is AGIL).
# Then BC vs AGIL vs TAGIL over `seeds` runs (Table 2): validation action accuracy and the game
# score of ALE rollouts (eval.rollouts episodes) as mean ± std, Welch's t-test of TAGIL vs AGIL.
# Each agil cell reads the same seed's gaze_model=agil gaze run, each tagil cell its gaze_model=tgaze run;
# the cells train as the paper does (experiment=tagil_paper: up to 1000 epochs, early stopping
# on validation loss with patience 40, the best epoch kept).
name: tagil
command: train-tagil
kind: grid
base: [experiment=tagil_paper]
grid:
  imitation: [bc, agil, tagil]
seeds: 10
eval_episodes: 0
metrics:
  accuracy: eval/accuracy
  score: eval/score_mean
ttest:
  factor: imitation
  a: tagil
  b: agil
  metric: accuracy
checkpoint_from:          # where a cell's gaze.checkpoint comes from
  key: gaze.checkpoint
  study: gaze
  factor: imitation       # the cell's imitation net -> the gaze study's cell of the same seed
  cells:                  # (bc is not listed: it reads no gaze net)
    agil: {gaze_model: agil}
    tagil: {gaze_model: tgaze}
studies:
  gaze:
    command: train-gaze
    base: [dataset=atari_head, difficulty.min_predicted_hard_ratio=0.25]
    grid:
      gaze_model: [agil, tgaze]
    metrics:
      iou_tagil: eval/iou_tagil   # TAGIL's definition: target > 0.3, prediction > mean + std
      iou@0.3: eval/iou@0.3       # ours: both maps min-max scaled, thresholded at 0.3
      kl: eval/kl
      cc: eval/cc
      hard_recall: eval/hard_recall
      hard_auc: eval/hard_auc     # ROC AUC of the difficulty logit: 0.5 is chance
      predicted_hard: eval/predicted_hard_fraction
      true_hard: eval/hard_fraction
    compare:                    # Table 1's question: does T-Gaze predict gaze better than AGIL's net?
      - {factor: gaze_model, a: tgaze, b: agil, metric: iou_tagil}
      - {factor: gaze_model, a: tgaze, b: agil, metric: kl}
