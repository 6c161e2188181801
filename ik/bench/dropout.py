#!/usr/bin/env python3
"""Detection dropout on a real pipeline run (issue 5: "with 30 % of the detections removed at
random, joint_angle_rmse_deg stays within 1.5x of the full-data value").

  ik/bench/dropout.py MUYBRIDGE RESULTS WORK [--fraction 0.3] [--seed 1 | --seeds 1 2 ...]
                      [solve options...]

RESULTS is a results folder of `muybridge process` or `track` (tracks2d.csv and inputs/).
Copies are made under WORK: full/ (tracks2d.csv as it is) and drop/ (FRACTION of the tag
detections removed at random with SEED: whole tags in one camera and frame, as a lost detection
is; drop_S/ for each of several --seeds). Each is triangulated, solved (`muybridge solve` with
the remaining options) and reported against truth; the ik figures and the ratio of each drop
to full are printed, and with several seeds their median and how many exceed 1.5x. Which
joints go unseen in which frames is luck, so one seed says little: the median over many does.
"""
import argparse
import csv
import json
import os
import random
import shutil
import statistics
import subprocess
import sys


def copy_inputs(src, dst, fraction, seed):
    shutil.rmtree(dst, ignore_errors=True)
    os.makedirs(dst)
    shutil.copytree(os.path.join(src, 'inputs'), os.path.join(dst, 'inputs'))
    rng = random.Random(seed)
    lost = {}
    with open(os.path.join(src, 'tracks2d.csv'), newline='') as f, \
            open(os.path.join(dst, 'tracks2d.csv'), 'w', newline='') as g:
        rows = csv.reader(f)
        out = csv.writer(g)
        out.writerow(next(rows))  # frame,camera,tag,corner,...
        for row in rows:
            key = (row[0], row[1], row[2])
            if key not in lost:
                lost[key] = fraction > 0 and rng.random() < fraction
            if not lost[key]:
                out.writerow(row)
    return sum(lost.values()), len(lost)


def run(muybridge, folder, solve_args):
    for cmd in (['triangulate', folder], ['solve', folder] + solve_args, ['report', folder]):
        p = subprocess.run([muybridge] + cmd, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f'dropout.py: {" ".join(cmd)} failed: {p.stderr.strip()}')
    with open(os.path.join(folder, 'report.json')) as f:
        report = json.load(f)
    return report['ik'], report.get('triangulation', {})


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('muybridge')
    ap.add_argument('results')
    ap.add_argument('work')
    ap.add_argument('--fraction', type=float, default=0.3)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--seeds', type=int, nargs='+', help='several dropout seeds (median ratio)')
    args, solve_args = ap.parse_known_args()
    seeds = args.seeds or [args.seed]
    runs = [('full', 0.0, 0)] + [('drop' if len(seeds) == 1 else f'drop_{s}', args.fraction, s)
                                 for s in seeds]
    figures = {}
    for name, fraction, seed in runs:
        folder = os.path.join(args.work, name)
        lost, total = copy_inputs(args.results, folder, fraction, seed)
        ik, tri = run(args.muybridge, folder, solve_args)
        figures[name] = ik
        print(f'{name}: {lost}/{total} tag detections removed; reconstructed_fraction '
              f'{tri.get("reconstructed_fraction")}, filled_samples {tri.get("filled_samples")}; '
              f'joint_angle_rmse_deg {ik.get("joint_angle_rmse_deg")}, joint_position_rmse_mm '
              f'{ik.get("joint_position_rmse_mm")}, solved_fraction {ik.get("solved_fraction")}',
              flush=True)
    a = figures['full'].get('joint_angle_rmse_deg')
    ratios = []
    for name, _, seed in runs[1:]:
        b = figures[name].get('joint_angle_rmse_deg')
        if a and b:
            ratios.append(b / a)
            print(f'dropped / full joint_angle_rmse_deg (seed {seed}): {b / a:.2f} (target <= 1.5)')
    if len(ratios) > 1:
        print(f'median over {len(ratios)} seeds: {statistics.median(ratios):.2f}; '
              f'over 1.5: {sum(r > 1.5 for r in ratios)}; largest {max(ratios):.2f}')


if __name__ == '__main__':
    main()
