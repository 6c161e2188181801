#!/usr/bin/env python3
"""Segment lengths recovered by subject calibration, over seeds (issue 5: "segment lengths
recovered within 1 %", on takes made with --subject-error 10).

  ik/bench/subject_lengths.py MUYBRIDGE WORK [--seeds 0 1] [--takes horse walk rom]

For each seed, renders under WORK (once; an existing take is reused) the issue's takes with
`--subject-error 10 --preset realistic --seed S`:
  horse  horse-gallop, muybridge-line, 12 cameras, 1280x720, 60 frames
  walk   human-walk, ring, 8 cameras, 30 frames
  rom    human-rom (the walk subject's range-of-motion trial), ring, 8 cameras, 90 frames
then runs `muybridge process` on them: the horse alone; the walk alone with `--subject
calibrate` (the walk calibrating itself); and rom with walk together (`--subject auto`, the
default: the walk is solved with the subject its trial calibrated). It prints, per take and
mode, the worst segment-length error (all lengths, and the ones the take decided), the
joint with it, and the joint angle and position errors.
"""
import argparse
import json
import os
import subprocess
import sys

TAKES = {
    'horse': ['--scene', 'horse-gallop', '--rig', 'muybridge-line', '--cameras', '12',
              '--size', '1280x720', '--frames', '60'],
    'walk': ['--scene', 'human-walk', '--rig', 'ring', '--cameras', '8', '--frames', '30'],
    'rom': ['--scene', 'human-rom', '--rig', 'ring', '--cameras', '8', '--frames', '90'],
}


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit('failed: ' + ' '.join(cmd) + '\n' + r.stderr)


def take(muybridge, work, name, seed):
    path = os.path.join(work, f'{name}_s{seed}')
    if not os.path.exists(os.path.join(path, 'take.json')):
        run([muybridge, 'synth'] + TAKES[name] +
            ['--preset', 'realistic', '--subject-error', '10', '--seed', str(seed), '--out', path])
    return path


def row(seed, label, report_path):
    ik = json.load(open(report_path))['ik']
    per = ik['per_segment_length_error_pct']
    worst = max(per, key=per.get)
    print(f"{seed:>4}  {label:<22} {ik['segment_length_error_max_pct']:7.2f} "
          f"{ik.get('segment_length_error_max_pct_observable', float('nan')):7.2f}  "
          f"{worst:<12} {ik['joint_angle_rmse_deg']:7.3f} {ik['joint_position_rmse_mm']:7.2f}  "
          f"{ik.get('subject_trial') or ik['subject'].split('/')[-1]}")
    return ik['segment_length_error_max_pct']


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('muybridge')
    ap.add_argument('work')
    ap.add_argument('--seeds', type=int, nargs='+', default=[0, 1])
    ap.add_argument('--takes', nargs='+', default=['horse', 'walk', 'rom'],
                    choices=['horse', 'walk', 'rom'])
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    print('seed  take (mode)            worst %  decided %  worst joint   angle°  pos mm  subject')
    worst = []
    for seed in a.seeds:
        paths = {n: take(a.muybridge, a.work, n, seed) for n in a.takes}
        out = os.path.join(a.work, f'out_s{seed}')
        if 'horse' in paths:
            run([a.muybridge, 'process', paths['horse'], '--out', out])
            worst.append(row(seed, 'horse', os.path.join(out, f'horse_s{seed}', 'report.json')))
        if 'walk' in paths:
            solo = os.path.join(a.work, f'out_s{seed}_self')
            run([a.muybridge, 'process', paths['walk'], '--out', solo, '--subject', 'calibrate'])
            row(seed, 'walk (itself)', os.path.join(solo, f'walk_s{seed}', 'report.json'))
        if 'rom' in paths:
            run([a.muybridge, 'process', paths['rom']] +
                ([paths['walk']] if 'walk' in paths else []) + ['--out', out])
            worst.append(row(seed, 'rom', os.path.join(out, f'rom_s{seed}', 'report.json')))
            if 'walk' in paths:
                worst.append(row(seed, 'walk (paired with rom)',
                                 os.path.join(out, f'walk_s{seed}', 'report.json')))
    print(f'worst over horse, rom and the paired walk: {max(worst):.2f} %' if worst else '')


if __name__ == '__main__':
    main()
