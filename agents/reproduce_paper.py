"""Reproduces the study's trolley simulations (Li et al., *Nonlinear Dynamic
Modeling and Simulation of Circular Crane Anti-sway Payload*) with
cranegym's exact model.

The study simulates a trolley on a 42 m bridge carrying a payload on a 10 m
rope (Adams): accelerations of 0.2, 0.4 and 0.6 m/s² for 10 s followed by
constant speed (its Fig. 5 and Table 2), and an acceleration phase of about
ten swing periods (62.8 s, its Fig. 6: swing 1.21° → 0.03°). Here the trolley
is a kinematic drive (the study prescribes its velocity profile) on an
unbounded runway, the bridge is still, and the swing is integrated without
small-angle simplification.

Run: ``python -m agents.reproduce_paper [--out DIR]``. Prints the comparison
table and writes ``DIR/paper_reproduction.csv`` and ``DIR/swing_vs_time.png``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import cranegym
from agents.atomic import replace_file, write_csv

ROPE = 10.0
GRAVITY = 9.81
DT = 0.01
COAST = 40.0
# The study's Table 2 and its optimized case.
STUDY_TABLE2 = {0.2: 0.05, 0.4: 0.10, 0.6: 0.15}
STUDY_OPTIMIZED = (1.21, 0.03)
STUDY_OPTIMIZED_TIME = 62.8
STUDY_PERIOD = 6.396
# The bounds the comparison's claims are judged by, each stated here only:
# the simulation against the small-angle closed form, and the study's
# Table 2 read as radians against the simulation.
CLOSED_FORM_TOLERANCE = 0.003
RADIANS_TOLERANCE = 0.30


def run(acceleration: float, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Times, swing angle α [rad], its rate, and the number of acceleration steps
    for a trolley accelerating for ``duration`` s, then coasting."""
    steps = round(duration / DT)
    dt = duration / steps
    inputs = np.zeros((steps + round(COAST / dt), 3))
    inputs[:steps, 1] = acceleration
    params = {"trolley_min": -1.0e4, "trolley_max": 1.0e4, "gravity": GRAVITY}
    states = cranegym.simulate(params, [0.0, 0.0, ROPE, 0.0, 0.0], [0.0] * 5, inputs, dt, drive="kinematic", substeps=2)
    return np.arange(len(states)) * dt, states[:, 3], states[:, 8], steps


def summary(acceleration: float, duration: float) -> dict[str, float]:
    t, alpha, alpha_dot, steps = run(acceleration, duration)
    omega = math.sqrt(GRAVITY / ROPE)
    residual = math.degrees(math.hypot(alpha[-1], alpha_dot[-1] / omega))
    return {
        "acceleration": acceleration,
        "duration": duration,
        "peak_during_deg": math.degrees(np.max(np.abs(alpha[: steps + 1]))),
        "residual_deg": residual,
        "analytic_peak_deg": math.degrees(2.0 * math.atan(acceleration / GRAVITY)),
        "analytic_residual_deg": math.degrees(2.0 * acceleration / GRAVITY * abs(math.sin(omega * duration / 2.0))),
    }


def within(gap: float, tolerance: float, digits: int) -> str:
    """Says "within" ``tolerance`` or "not within" it, as the largest relative ``gap`` found is, and gives that gap."""
    return f"{'' if gap <= tolerance else 'not '}within {100 * tolerance:.{digits}f} % (largest gap {100 * gap:.2f} %)"


def print_table(rows: list[dict[str, float]]) -> None:
    """The scenarios' swing beside the closed forms and the study's figures, as a markdown table."""
    header = (
        "| acceleration [m/s²] | phase [s] | peak swing during [°] | analytic 2·atan(a/g) [°] | residual swing [°] "
        "| analytic (2a/g)·|sin(ωT/2)| [°] | study [°] |"
    )
    print(header)
    print("|" + "---|" * 7)
    for row in rows:
        if row["duration"] == 10.0:
            study = f"{STUDY_TABLE2[row['acceleration']]:.2f}"
        elif row["duration"] == STUDY_OPTIMIZED_TIME:
            study = f"{STUDY_OPTIMIZED[0]:.2f} → {STUDY_OPTIMIZED[1]:.2f}"
        else:
            study = "—"
        print(
            f"| {row['acceleration']:.1f} | {row['duration']:.2f} | {row['peak_during_deg']:.3f} | "
            f"{row['analytic_peak_deg']:.3f} | {row['residual_deg']:.4f} | {row['analytic_residual_deg']:.4f} | {study} |"
        )


def print_verdicts(rows: list[dict[str, float]], period: float, optimized_a: float) -> None:
    """Where the simulation agrees with the study and where it differs, each verdict computed from the numbers."""
    table2 = rows[:3]
    ratio = rows[0]["residual_deg"] / STUDY_TABLE2[0.2]
    closed_form_gap = max(abs(r["residual_deg"] / r["analytic_residual_deg"] - 1.0) for r in table2)
    radians_gap = max(abs(math.degrees(STUDY_TABLE2[r["acceleration"]]) / r["residual_deg"] - 1.0) for r in table2)
    # The residual swing is linear in the acceleration (small angles): the
    # acceleration whose 10 s phase leaves the study's 1.21°, and a check.
    optimized_guess = optimized_a * STUDY_OPTIMIZED[0] / rows[0]["residual_deg"]
    optimized_check = summary(optimized_guess, 10.0)["residual_deg"]
    print(
        "\nWhere they agree: the swing is proportional to the acceleration (0.2 : 0.4 : 0.6 gives "
        f"{rows[0]['residual_deg']:.2f} : {rows[1]['residual_deg']:.2f} : {rows[2]['residual_deg']:.2f}°, as the study's "
        "0.05 : 0.10 : 0.15), and an acceleration phase lasting a whole number of swing periods leaves almost no "
        f"residual swing ({rows[4]['residual_deg']:.4f}° after exactly 10 periods, {10 * period:.2f} s)."
    )
    print(
        f"Where they differ: the study's Table 2 angles are {ratio:.0f} times smaller than the physical swing of a "
        f"10 m pendulum under these accelerations (the simulation and the small-angle closed form are "
        f"{within(closed_form_gap, CLOSED_FORM_TOLERANCE, 1)} of each other); read as radians they are "
        f"{within(radians_gap, RADIANS_TOLERANCE, 0)} of it"
        f"{', which suggests a unit slip in the table' if radians_gap <= RADIANS_TOLERANCE else ''}. Its 62.8 s "
        f"phase is 10 × 2π s, ten periods only for l = g; on a 10 m rope it leaves {rows[3]['residual_deg']:.2f}°, "
        f"and the study's own stated period ({STUDY_PERIOD} s, which would need l = {GRAVITY * (STUDY_PERIOD / (2 * math.pi)) ** 2:.2f} m) "
        f"gives yet another phase. The study does not give the acceleration of its optimized case; {STUDY_OPTIMIZED[0]}° is the "
        f"residual of a 10 s phase at {optimized_guess:.3f} m/s² (simulated: {optimized_check:.3f}°)."
    )


def plot(path: Path, period: float, optimized_a: float) -> None:
    """Swing against time for the three accelerations and the three phase lengths, written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for a in (0.2, 0.4, 0.6):
        t, alpha, _, _ = run(a, 10.0)
        ax1.plot(t, np.degrees(alpha), label=f"a = {a} m/s² for 10 s")
    ax1.axvline(10.0, color="0.5", ls=":")
    ax1.set(xlabel="time [s]", ylabel="radial swing α [°]", title="Acceleration then constant speed (l = 10 m)")
    ax1.legend()
    for duration, label in ((10.0, "10 s"), (STUDY_OPTIMIZED_TIME, "62.8 s (study)"), (10 * period, f"{10 * period:.2f} s = 10 periods")):
        t, alpha, _, _ = run(optimized_a, duration)
        ax2.plot(t, np.degrees(alpha), label=label, lw=0.9)
    ax2.set(xlabel="time [s]", ylabel="radial swing α [°]", title=f"Phase length at a = {optimized_a} m/s²")
    ax2.legend()
    fig.tight_layout()
    replace_file(path, lambda temporary: fig.savefig(temporary, dpi=120))
    plt.close(fig)


def run_and_report(out: Path) -> None:
    """Runs the scenarios, prints the comparison and writes the CSV and the plot into ``out``."""
    out.mkdir(parents=True, exist_ok=True)

    period = 2.0 * math.pi * math.sqrt(ROPE / GRAVITY)
    rows = [summary(a, 10.0) for a in (0.2, 0.4, 0.6)]
    optimized_a = 0.2
    rows += [summary(optimized_a, STUDY_OPTIMIZED_TIME), summary(optimized_a, 10.0 * period)]

    print(f"Rope {ROPE} m: small-angle period 2π√(l/g) = {period:.3f} s (the study states {STUDY_PERIOD} s).\n")
    print_table(rows)
    print_verdicts(rows, period, optimized_a)
    csv_path = out / "paper_reproduction.csv"
    write_csv(csv_path, rows)
    plot_path = out / "swing_vs_time.png"
    plot(plot_path, period, optimized_a)
    print(f"\nWrote {csv_path} and {plot_path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    run_and_report(parser.parse_args().out)


if __name__ == "__main__":
    main()
