# Variant of kitchen.yaml: the scripted expert turns the hand by up to 0.4 rad about each world axis as it backs off
# after every subtask (dataset.retreat_turn), so the data's subtasks start from varied hand orientations. The RL
# policies' stage-2 hands stand 27-31 degrees (one 90) off the expert's (docs/benchmarks.md item 12): do skills learnt
# from such data work from there? Everything else is kitchen.yaml's.
base_config: kitchen.yaml
dataset:
  retreat_turn: 0.4
