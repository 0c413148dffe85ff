#!/usr/bin/env python3
"""Scores Kleefsman runs (`meshfree run scenes/kleefsman.toml ...` output folders) over the
impact and the whole run, with the figures of docs/validation.md, "The impact noise":

  python3 docs/validation/impact_noise.py [--t-end 1.5] RUN_DIR...

Per run: the impulses of P1 and P3 (trapezoid sums over 0..t_end) on the face (`P1_Pa`) and by
Eq. 16 (`P1e_Pa`) against data/kleefsman_experiment.csv, the first P1 peak by Eq. 16 (the
largest value in 0.3-0.8 s), the minimum of P1 on the face there, the high-frequency content
of P1 (RMS of the series minus its centred 20 ms running mean over 0.4-1.5 s), the H2 / H4
RMSE over 0..t_end, H2 at 1 s, and the top-of-box impulses P5-P8 (face; Eq. 16)."""
import bisect, csv, math, os, sys

HERE = os.path.dirname(os.path.abspath(__file__))
EXPERIMENT = os.path.join(HERE, "..", "..", "data", "kleefsman_experiment.csv")


def load(path):
    rows = list(csv.reader(open(path)))
    values = [list(map(float, r)) for r in rows[1:] if r]
    return {k: [v[i] for v in values] for i, k in enumerate(rows[0])}


def impulse(t, v, t_end):
    return sum(0.5 * (v[i] + v[i - 1]) * (t[i] - t[i - 1])
               for i in range(1, len(t)) if t[i] <= t_end + 1e-9)


def high_frequency(t, v, t0=0.4, t1=1.5, width=0.02):
    squares = []
    for i, ti in enumerate(t):
        if t0 <= ti <= t1:
            a, b = bisect.bisect_left(t, ti - width / 2), bisect.bisect_right(t, ti + width / 2)
            squares.append((v[i] - sum(v[a:b]) / (b - a)) ** 2)
    return math.sqrt(sum(squares) / len(squares))


def rmse(run, exp, key, t_end):
    te, total, n = exp["time_s"], 0.0, 0
    for ti, v in zip(run["time_s"], run[key]):
        if ti > t_end:
            break
        k = bisect.bisect_left(te, ti)
        if k < len(te):
            total, n = total + (v - exp[key][k]) ** 2, n + 1
    return math.sqrt(total / n)


def main(args):
    t_end = 6.0
    if args[:1] == ["--t-end"]:
        t_end, args = float(args[1]), args[2:]
    exp = load(EXPERIMENT)
    measured = {k: impulse(exp["time_s"], exp[k], t_end) for k in ("P1_Pa", "P3_Pa")}
    print(f"experiment over 0-{t_end} s: I(P1) {measured['P1_Pa']:.0f}, I(P3) {measured['P3_Pa']:.0f} Pa s;"
          f" HF of P1 {high_frequency(exp['time_s'], exp['P1_Pa']):.0f} Pa")
    for d in args:
        run = load(os.path.join(d, "probes.csv"))
        t = run["time_s"]
        if t[-1] < t_end - 1e-6:
            print(f"{d}: reaches only {t[-1]} s")
            continue

        def score(key, base):
            i = impulse(t, run[key], t_end)
            return f"{i:.0f} ({100 * (i / measured[base] - 1):+.1f} %)"

        window = [(v, ti) for v, ti in zip(run["P1e_Pa"], t) if 0.3 <= ti <= 0.8]
        peak = max(window)
        low = min(v for v, ti in zip(run["P1_Pa"], t) if 0.3 <= ti <= 0.8)
        at_1s = run["H2_m"][bisect.bisect_left(t, 1.0)]
        top = lambda suffix: ", ".join(f"{impulse(t, run[f'P{k}{suffix}_Pa'], t_end):.0f}" for k in range(5, 9))
        print(f"{d}: I(P1) {score('P1_Pa', 'P1_Pa')} face / {score('P1e_Pa', 'P1_Pa')} Eq. 16;"
              f" I(P3) {score('P3_Pa', 'P3_Pa')} / {score('P3e_Pa', 'P3_Pa')};"
              f" first P1 peak {peak[0] / 1e3:.1f} kPa at {peak[1]:.3f} s, P1 min {low / 1e3:.1f} kPa;"
              f" HF P1 {high_frequency(t, run['P1_Pa']) / 1e3:.2f} / {high_frequency(t, run['P1e_Pa']) / 1e3:.2f} kPa;"
              f" RMSE H2 {rmse(run, exp, 'H2_m', t_end):.4f} H4 {rmse(run, exp, 'H4_m', t_end):.4f} m;"
              f" H2 at 1 s {at_1s:.3f} m; top face {top('')}; top Eq. 16 {top('e')}")


if __name__ == "__main__":
    main(sys.argv[1:])
