#!/usr/bin/env python3
# Classifies the visible views (truth/tracks2d.csv, DESIGN.md section 4) that a tracks2d.csv
# has no `detected` sample for: by shortest projected edge, view angle, image speed, distance
# to the border, an occluded neighbouring frame, camera and tag; counts detections of tags not
# in truth, of views truth marks not visible, and with a corner more than 3 px off.
#
#   python3 classify_misses.py TAKE TRACKS2D.csv [MISSES.csv]
# MISSES.csv (optional): frame,camera,tag,edge_px,angle_deg,speed_px,border_px,neighbour_hidden,
# tracked per missed view. Plain Python 3 (no numpy).
import csv, json, math, sys, collections
take, tracks = sys.argv[1], sys.argv[2]
cams = {c['name']: c for c in json.load(open(take + '/truth/cameras.json'))['cameras']}
def centre(c):
    R, t = c['R'], c['t']
    return [-(R[0][i]*t[0] + R[1][i]*t[1] + R[2][i]*t[2]) for i in range(3)]
C = {n: centre(c) for n, c in cams.items()}
truth = collections.defaultdict(dict)  # (f,cam,tag) -> corner -> (u,v); vis
vis = {}
for r in csv.DictReader(open(take + '/truth/tracks2d.csv')):
    k = (int(r['frame']), r['camera'], int(r['tag']))
    truth[k][int(r['corner'])] = (float(r['u']), float(r['v']))
    vis[k] = r['visible'] == '1'
m3 = collections.defaultdict(dict)
for r in csv.DictReader(open(take + '/truth/markers3d.csv')):
    m3[(int(r['frame']), int(r['tag']))][int(r['corner'])] = [float(r[a]) for a in 'xyz']
det = collections.defaultdict(set); trk = set()
errs = collections.defaultdict(list)
for r in csv.DictReader(open(tracks)):
    k = (int(r['frame']), r['camera'], int(r['tag']))
    if r['source'] == 'detected': det[k].add(int(r['corner']))
    else: trk.add(k)
    c = int(r['corner'])
    if r['source'] == 'detected' and c >= 0 and k in truth and c in truth[k]:
        u, v = truth[k][c]; errs[k].append(math.hypot(float(r['u']) - u, float(r['v']) - v))
def sub(a, b): return [a[i]-b[i] for i in range(3)]
def cross(a, b): return [a[1]*b[2]-a[2]*b[1], a[2]*b[0]-a[0]*b[2], a[0]*b[1]-a[1]*b[0]]
def dot(a, b): return sum(a[i]*b[i] for i in range(3))
def norm(a): return math.sqrt(dot(a, a))
rows = []
for k, v in vis.items():
    if not v: continue
    f, cam, tag = k
    q = truth[k]
    edges = [math.hypot(q[(i+1)%4][0]-q[i][0], q[(i+1)%4][1]-q[i][1]) for i in range(4)]
    p = m3[(f, tag)]
    n = cross(sub(p[1], p[0]), sub(p[3], p[0])); cc = [sum(p[i][j] for i in range(4))/4 for j in range(3)]
    d = sub(C[cam], cc)
    ang = math.degrees(math.acos(max(-1, min(1, abs(dot(n, d))/norm(n)/norm(d)))))
    sp = []
    for g in (f-1, f+1):
        if (g, cam, tag) in truth and 0 in truth[(g, cam, tag)]:
            sp.append(max(math.hypot(truth[(g,cam,tag)][i][0]-q[i][0], truth[(g,cam,tag)][i][1]-q[i][1]) for i in range(4)))
    speed = max(sp) if sp else 0
    W, H = cams[cam]['width'], cams[cam]['height']
    border = min(min(q[i][0], q[i][1], W-1-q[i][0], H-1-q[i][1]) for i in range(4))
    nb = [vis.get((g, cam, tag)) for g in (f-1, f+1)]
    neigh_hidden = any(x is False for x in nb)
    rows.append(dict(k=k, edge=min(edges), ang=ang, speed=speed, border=border, nh=neigh_hidden,
                     det=k in det, trk=(k in trk) and k not in det, dist=norm(d)))
def table(name, keyf, bins):
    print(f'\n{name}: bin  visible  missed  miss%  share_of_misses  tracked_only')
    tot_miss = sum(1 for r in rows if not r['det'])
    for lo, hi in bins:
        sel = [r for r in rows if lo <= keyf(r) < hi]
        if not sel: continue
        miss = sum(1 for r in sel if not r['det']); t = sum(1 for r in sel if r['trk'])
        print(f'  [{lo},{hi})  {len(sel):6d} {miss:6d} {100*miss/len(sel):6.1f}% {100*miss/max(1,tot_miss):6.1f}%  {t}')
print('visible', len(rows), 'detected', sum(r['det'] for r in rows), 'rate', sum(r['det'] for r in rows)/len(rows),
      'tracked-only', sum(r['trk'] for r in rows))
table('shortest edge px', lambda r: r['edge'], [(16,20),(20,24),(24,28),(28,32),(32,40),(40,60),(60,1e9)])
table('view angle deg', lambda r: r['ang'], [(0,30),(30,45),(45,55),(55,65),(65,70),(70,75.1)])
table('speed px/frame (max corner)', lambda r: r['speed'], [(0,2),(2,5),(5,10),(10,20),(20,40),(40,1e9)])
table('border px', lambda r: r['border'], [(-1e9,5),(5,10),(10,20),(20,50),(50,1e9)])
table('neighbour frame not visible', lambda r: int(r['nh']), [(0,1),(1,2)])
cl = sorted(set(r['k'][1] for r in rows))
print('\ncamera: visible missed miss%')
for c in cl:
    sel = [r for r in rows if r['k'][1] == c]; miss = sum(1 for r in sel if not r['det'])
    print(f'  {c} {len(sel)} {miss} {100*miss/len(sel):.1f}%')
tags = sorted(set(r['k'][2] for r in rows))
print('\ntag: visible missed')
for t in tags:
    sel = [r for r in rows if r['k'][2] == t]; miss = sum(1 for r in sel if not r['det'])
    if miss: print(f'  tag {t}: {len(sel)} {miss} {100*miss/len(sel):.0f}%', end=';')
print()
# false / wrong detections: detected views truth marks not visible or not present
nf = sum(1 for k in det if k not in vis); nv = sum(1 for k in det if k in vis and not vis[k])
bad = [(max(e), k) for k, e in errs.items() if e and max(e) > 3]
print('\ndetections of tags absent from truth:', nf, ' of non-visible views:', nv, ' detections with a corner >3 px off:', len(bad))
for e, k in sorted(bad, reverse=True)[:10]: print('   ', k, round(e, 1), 'visible' if vis.get(k) else 'not visible')
if len(sys.argv) > 3:
    with open(sys.argv[3], 'w') as out:
        for r in rows:
            if not r['det']:
                f, c, t = r['k']; out.write(f"{f},{c},{t},{r['edge']:.1f},{r['ang']:.1f},{r['speed']:.1f},{r['border']:.0f},{int(r['nh'])},{int(r['trk'])}\n")
# missed views with a detection of the same tag in the same camera within k frames
print('\nmissed views whose (camera, tag) is detected within k frames:')
miss = [r for r in rows if not r['det']]
for kk in (1, 2, 4, 8, 30):
    n = sum(1 for r in miss if any((r['k'][0]+g, r['k'][1], r['k'][2]) in det for g in range(-kk, kk+1) if g))
    print(f'  k={kk}: {n} of {len(miss)}')
