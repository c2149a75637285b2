"""Render docs/review.png from the same series `hgobs identify --rrd` records.

The fixture's fit, as the recording's default blueprint lays it out: per joint the
measured vs predicted torque with the residual, the deflection, and the paper
method's pointwise stiffness beside the whole-log estimate ± 2σ.

    pip install . && python docs/render_review.py [OUT.png]   (default: docs/review.png)
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib as mpl

mpl.use("Agg")
import matplotlib.pyplot as plt

from hgcli.identify.settings import IdentifySettings
from hgcli.review.series import build
from hgcli.robot import load_robot
from hgcli.workflow import identify_log

ROOT = Path(__file__).parents[1]
WINDOW_S = (3.0, 5.0)  # torque and deflection shown over this stretch [s]


def main() -> None:
    robot = load_robot(ROOT / "fixtures" / "planar2" / "robot.toml")
    settings = IdentifySettings()
    report = identify_log(ROOT / "fixtures" / "planar2" / "log.mcap", robot, settings)
    series = build(report, settings)
    t = (series.stamps_ns - series.stamps_ns[0]) * 1e-9
    near = (t >= WINDOW_S[0]) & (t <= WINDOW_S[1])
    fig, axes = plt.subplots(3, len(series.joints), figsize=(11, 7.5), sharex="row")
    for col, joint in enumerate(series.joints):
        ax = axes[0, col]
        ax.plot(t[near], joint.torque_nm[near], color="0.2", lw=1.6, label="measured u")
        if joint.predicted_torque_nm is not None and joint.residual_nm is not None:
            ax.plot(t[near], joint.predicted_torque_nm[near], color="tab:orange", lw=1.0,
                    label="predicted û (identified model)")  # fmt: skip
            ax.plot(t[near], joint.residual_nm[near], color="tab:red", lw=0.8,
                    label="residual u − û")  # fmt: skip
        ax.set_title(f"{joint.name}: motor torque [N·m]")
        ax.legend(loc="upper right", fontsize=7)
        ax = axes[1, col]
        ax.plot(t[near], joint.deflection_rad[near] * 1e3, color="tab:blue", lw=1.0)
        ax.set_title(f"{joint.name}: deflection q − θ [mrad]")
        ax.set_xlabel("t [s]")
        ax = axes[2, col]
        ax.plot(t, joint.pointwise_stiffness, ",", color="tab:purple", alpha=0.5,
                label="paper Ê(t)")  # fmt: skip
        if joint.stiffness is not None and joint.stiffness_std is not None:
            e, s = joint.stiffness, joint.stiffness_std
            ax.axhline(e, color="k", lw=1.0, label=f"estimate {e:.2f} ± {s:.2f} (1σ)")
            ax.axhspan(e - 2 * s, e + 2 * s, color="0.6", alpha=0.4, label="± 2σ")
            ax.set_ylim(e * 0.9, e * 1.1)
        if joint.paper_stiffness is not None and joint.paper_stiffness_std is not None:
            ax.axhline(joint.paper_stiffness, color="tab:purple", lw=1.0, ls="--",
                       label=f"paper estimate {joint.paper_stiffness:.1f}")  # fmt: skip
        ax.set_title(f"{joint.name}: stiffness [N·m/rad]")
        ax.set_xlabel("t [s]")
        ax.legend(loc="upper right", fontsize=7)
    fig.suptitle(f"hgobs review of {report.log.path.name} ({report.robot.name})")
    fig.tight_layout()
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "review.png"
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    main()
