"""Voxel against time weighting (settings ``weighting``) on the sample operators: each arm's
exact answer under both, and the recorded motion replayed at each (app.replay), on the
training recording and on the unseen test recording.

Prints, per operator and arm, the two bases and the replay's share of time with a joint
within 10 % of a limit, unreachable, and its mean score per sample, then the means over all.

Run: python bench/bench_weighting.py [operator_a ...]
"""

import sys

import numpy as np

from app import logs, optimize, pattern, replay
from app.resources import SAMPLE_LOGS
from app.settings import Settings
from app.simulate import SAMPLE_OPERATORS

WEIGHTINGS = ("voxel", "time")


def main() -> None:
    ops = sys.argv[1:] or [op.name for op in SAMPLE_OPERATORS]
    totals = {(w, split): [] for w in WEIGHTINGS for split in ("train", "test")}
    print(f"{'operator':<11} {'arm':<6} {'weighting':<9} {'base X, Y [cm], Θ [°]':<22} "
          f"{'near limit train / test':<24} {'unreachable train / test':<25} mean score train / test")
    for op in ops:
        train = logs.load(SAMPLE_LOGS / op / "train")
        test = logs.load(SAMPLE_LOGS / op / "test", frame_of=train)
        for arm in ("left", "right"):
            tr, te = train.arm(arm), test.arm(arm)
            wp = pattern.analyze(tr.positions, tr.rotations, Settings().workspace, durations=tr.durations())
            for w in WEIGHTINGS:
                s = Settings(weighting=w)
                base = optimize.answer_arm(arm, wp, s).refined.base
                got = {}
                for split, traj in (("train", tr), ("test", te)):
                    got[split] = replay.replay(traj, base.to_array(), s.base_z).summary()
                    totals[(w, split)].append(got[split])
                pct = lambda key, got=got: " / ".join(f"{100 * got[k][key]:5.2f} %" for k in ("train", "test"))  # noqa: E731
                print(f"{op:<11} {arm:<6} {w:<9} {base.x * 100:6.1f}, {base.y * 100:5.1f}, {base.theta_deg:6.1f}   "
                      f"{pct('near_limit_share'):<24} {pct('unreachable_share'):<25} "
                      + " / ".join(f"{got[k]['mean_score']:.3f}" for k in ("train", "test")))
    for w in WEIGHTINGS:
        mean = lambda key, split, w=w: 100 * np.mean([x[key] for x in totals[(w, split)]])  # noqa: E731
        print(f"mean, {w} weighting: near limit {mean('near_limit_share', 'train'):.1f} % / "
              f"{mean('near_limit_share', 'test'):.1f} %, unreachable {mean('unreachable_share', 'train'):.1f} % / "
              f"{mean('unreachable_share', 'test'):.1f} %, mean score "
              f"{np.mean([x['mean_score'] for x in totals[(w, 'train')]]):.3f} / "
              f"{np.mean([x['mean_score'] for x in totals[(w, 'test')]]):.3f} (train / test)")


if __name__ == "__main__":
    main()
