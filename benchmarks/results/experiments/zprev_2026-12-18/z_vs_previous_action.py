"""Does a skill's argument encode the action just before the skill? Per skill, cross-validated R^2 of a ridge
regression of the encoder's argument z (squash(mean_q) of each data window) on what precedes or starts the window:
the previous recorded action a_{start-1}, the first action a_start, the window's first observation s_start (all of
it, without the joint velocities 9..17, and the velocities alone), and s_start with a_{start-1}.

    python z_vs_previous_action.py DATASET EXTRACTION LIBRARY... [--episodes N]
"""
import argparse
from collections import defaultdict

import numpy as np
import torch as th
from sklearn.linear_model import RidgeCV
from sklearn.model_selection import cross_val_score

from sb3_extract.envs.kitchen_data import load_kitchen_dataset
from sb3_extract.library import SkillLibrary
from sb3_extract.offline.extraction_io import load_extraction

parser = argparse.ArgumentParser()
parser.add_argument("dataset")
parser.add_argument("extraction")
parser.add_argument("libraries", nargs="+")
parser.add_argument("--episodes", type=int, default=300)
args = parser.parse_args()

dataset = load_kitchen_dataset(args.dataset)
segments = defaultdict(list)
for s in load_extraction(args.extraction)[0].segments:
    segments[s.trajectory].append(s)
episodes = []
for index, ep in enumerate(dataset.iterate_episodes()):
    if index == args.episodes:
        break
    episodes.append((np.asarray(ep.observations, dtype=np.float32), np.asarray(ep.actions, dtype=np.float32),
                     sorted(segments[index], key=lambda s: s.start)))
QVEL = list(range(9, 18))


def r2(x: np.ndarray, y: np.ndarray) -> float:
    """Mean over z's dimensions of the 5-fold R^2 of a ridge fit (alpha chosen inside each fold)."""
    model = RidgeCV(alphas=np.logspace(-3, 3, 7))
    return float(np.mean([cross_val_score(model, x, y[:, j], cv=5, scoring="r2").mean() for j in range(y.shape[1])]))


for path in args.libraries:
    library = SkillLibrary.load(path)
    max_len = library.max_skill_len
    rows = defaultdict(lambda: defaultdict(list))
    for obs, actions, segs in episodes:
        windows = [(st, min(st + max_len, s.end), s.skill) for s in segs for st in range(s.start, s.end, max_len)]
        padded = np.zeros((len(windows), max_len, actions.shape[1]), dtype=np.float32)
        mask = np.zeros((len(windows), max_len), dtype=bool)
        for row, (st, end, _) in enumerate(windows):
            padded[row, : end - st] = actions[st:end]
            mask[row, : end - st] = True
        with th.no_grad():
            z = library.model.encode(th.from_numpy(padded), th.from_numpy(mask),
                                     th.as_tensor([k for _, _, k in windows])).numpy()
        for (st, _, skill), z_row in zip(windows, z, strict=True):
            if st == 0:
                continue  # no previous action
            r = rows[skill]
            r["z"].append(z_row)
            r["a_prev"].append(actions[st - 1])
            r["a_first"].append(actions[st])
            r["s"].append(obs[st])
    name = "/".join(path.rstrip("/").split("/")[-2:])  # the cache folder and its library/ (or final_library/)
    print(f"{name} ({library.model.config.decoder}, H={max_len}, start_from_previous_action="
          f"{library.uses_previous_action})")
    print(f"{'skill':>5} {'n':>5} {'a_prev':>7} {'a_first':>7} {'s':>7} {'s-qvel':>7} {'qvel':>7} {'s+a_prev':>8}"
          f" {'|a_prev-a_first|':>16}")
    for skill in sorted(rows):
        r = {k: np.asarray(v) for k, v in rows[skill].items()}
        if len(r["z"]) < 20:
            continue
        s_no_qvel = np.delete(r["s"], QVEL, axis=1)
        print(f"{skill:>5} {len(r['z']):>5} {r2(r['a_prev'], r['z']):>7.2f} {r2(r['a_first'], r['z']):>7.2f}"
              f" {r2(r['s'], r['z']):>7.2f} {r2(s_no_qvel, r['z']):>7.2f} {r2(r['s'][:, QVEL], r['z']):>7.2f}"
              f" {r2(np.hstack([r['s'], r['a_prev']]), r['z']):>8.2f}"
              f" {np.abs(r['a_prev'] - r['a_first']).mean():>16.3f}")
