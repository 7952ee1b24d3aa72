"""A library folder with the weights of one pretraining checkpoint, or the average of several, instead of the picked
epoch's (section 13).

    python checkpoint_library.py --run CACHE/library_extract_cl_<L> --epoch 392 --out DIR
    python checkpoint_library.py --run CACHE/library_extract_cl_<L> --epoch 375 --epoch 392 --out DIR   # averaged

Everything but the weights (skills, priors' inputs, clustering, stop rule) is the run's ``final_library``; the
weights are ``checkpoints/epoch_<E>.pt``'s (the run keeps its last two checkpoints), the moving average where the
run kept one. What for: replaying a later epoch beside the picked one says whether the pick is worth its cost.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch as th

from sb3_extract.library import SkillLibrary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a library run folder (final_library, checkpoints/)")
    parser.add_argument("--epoch", type=int, action="append", required=True,
                        help="a checkpoint's epoch (repeat it: the weights are averaged)")
    parser.add_argument("--out", type=Path, required=True, help="the library folder to write")
    args = parser.parse_args()
    library = SkillLibrary.load(args.run / "final_library", device="cpu")
    states, sources = [], []
    for epoch in args.epoch:
        path = args.run / "checkpoints" / f"epoch_{epoch:05d}.pt"
        if not path.is_file():
            kept = sorted(p.name for p in (args.run / "checkpoints").glob("epoch_*.pt"))
            raise SystemExit(f"no checkpoint {path}; the run keeps {kept or 'none'}")
        checkpoint = th.load(path, weights_only=True, map_location="cpu")
        if checkpoint.get("ema"):  # the run's weight average (ema_decay), read back as training does
            average = th.optim.swa_utils.AveragedModel(library.model)
            average.load_state_dict(checkpoint["ema"])
            states.append({key: value.clone() for key, value in average.module.state_dict().items()})
        else:
            states.append(checkpoint["model"])
        sources.append({"checkpoint": path.name, "epoch": checkpoint["epoch"], "step": checkpoint["step"]})
    library.model.load_state_dict({key: sum(state[key].double() for state in states).div(len(states)).to(value.dtype)
                                   for key, value in states[0].items()})
    # the metadata says where the weights came from, not the picked epoch's figures
    library.stats.setdefault("pretrain", {}).update(best_metric=None, best_epoch=None, best_value=None,
                                                    weights_from=sources)
    library.save(args.out)
    print(f"LIBRARY {args.out} (weights of {', '.join(str(source['epoch']) for source in sources)})")


if __name__ == "__main__":
    main()
