"""Probe (PyTorch, not part of groot): which policy input learns the oracle's actions from 64x64
tabletop frames on held-out layouts. The numbers in docs/experiments/tabletop-demo.md ("What stops the agent") came from:

  groot gen tabletop --episodes 4000 --seed 11 --frames stored --out p_train
  groot gen tabletop --episodes 500 --seed 999 --frames stored --out p_val
  python tools/probe.py --train p_train --val p_val --stem cnn --cond goal --steps 1000
  (--stem cnn|vit16|vit8|merge|merge1|state, --cond goal|none|early,
   --zpath linear|gauss|gauss_mu|gauss_ln|enc|enc1, --seg 8 --batch 256 for the model's batch shape)

BC is nats per action (two binned axes, 21 bins over +-0.035 m), on random single steps and on
the first 8 steps of each held-out episode (what groot's validation scores).
Needs: pip install torch numpy safetensors."""
import argparse, json, math, os, time
import numpy as np, torch, torch.nn as nn, torch.nn.functional as F
from safetensors.numpy import load_file

torch.set_num_threads(2)
p = argparse.ArgumentParser()
p.add_argument("--train"); p.add_argument("--val")
p.add_argument("--stem", default="cnn"); p.add_argument("--cond", default="goal")
p.add_argument("--steps", type=int, default=1500); p.add_argument("--batch", type=int, default=128)
p.add_argument("--lr", type=float, default=1e-3); p.add_argument("--state", type=float, default=0.0)
p.add_argument("--d", type=int, default=128); p.add_argument("--feed", type=int, default=0)
p.add_argument("--seg", type=int, default=1)
p.add_argument("--zpath", default="linear")  # linear | gauss | gauss_mu | gauss_ln
p.add_argument("--logvar0", type=float, default=0.0); p.add_argument("--zdim", type=int, default=64)
a = p.parse_args()
BINS, RANGE = 21, 0.035

def load(d):
    m = json.load(open(os.path.join(d, "manifest.json")))
    shards = [load_file(os.path.join(d, s["file"])) for s in m["shards"]]
    F_, A, S, idx = [], [], [], []
    base = 0
    for e in m["episodes"]:
        sh = shards[e["shard"]]; o, n = e["offset"], e["length"]
        F_.append(sh["frames"][o:o + n + 1]); A.append(sh["actions"][o:o + n]); S.append(sh["states"][o:o + n + 1])
        for t in range(n): idx.append((base + t, base + n, t))
        base += n + 1
    fr = torch.from_numpy(np.concatenate(F_)).permute(0, 3, 1, 2).contiguous()  # u8 [rows,3,64,64]
    st = np.concatenate(S)
    pos = np.concatenate([st[:, 0:2]] + [st[:, 2 + 7 * k:4 + 7 * k] for k in range(8)], 1)
    pos = (pos - np.tile([0.375, 0.0], 9)) / np.tile([0.225, 0.3048], 9)
    act = np.concatenate(A)
    bins = np.clip(np.rint((np.clip(act, -RANGE, RANGE) + RANGE) / (2 * RANGE) * (BINS - 1)), 0, BINS - 1)
    # action rows aligned with frame rows: pad one per episode
    ab = np.zeros((fr.shape[0], 2), np.int64); k = 0; r = 0
    for e in m["episodes"]:
        n = e["length"]; ab[r:r + n] = bins[k:k + n]; k += n; r += n + 1
    return fr, torch.from_numpy(ab), torch.from_numpy(pos.astype(np.float32)), np.array(idx)

def norm(x): return (x.float() / 255.0 - 0.2) / 0.1

class CNN(nn.Module):
    def __init__(s, cin, d):
        super().__init__()
        s.c = nn.Sequential(nn.Conv2d(cin, 32, 5, 2, 2), nn.ReLU(), nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(),
                            nn.Conv2d(64, d, 3, 2, 1), nn.ReLU())  # 8x8
        s.pos = nn.Parameter(torch.randn(1, d, 8, 8) * 0.02)
        s.out = 64
    def forward(s, x): return (s.c(x) + s.pos).flatten(2).transpose(1, 2)  # [B,64,d]

class ViT(nn.Module):
    def __init__(s, cin, d, patch=16):
        super().__init__()
        s.e = nn.Conv2d(cin, d, patch, patch); n = (64 // patch) ** 2
        s.pos = nn.Parameter(torch.randn(1, n, d) * 0.02)
        s.t = nn.TransformerEncoder(nn.TransformerEncoderLayer(d, 4, 4 * d, 0.0, "relu", batch_first=True, norm_first=True), 2)
        s.out = n
    def forward(s, x): return s.t(s.e(x).flatten(2).transpose(1, 2) + s.pos)

class Merge(nn.Module):
    """4x4-pixel patches -> Linear -> 2x2 merge -> Linear: an 8x8 grid; kernel = stride convs as matmuls."""
    def __init__(s, cin, d, c1=64, layers=0):
        super().__init__()
        s.l1 = nn.Linear(cin * 16, c1); s.l2 = nn.Linear(4 * c1, d)
        s.pos = nn.Parameter(torch.randn(1, 64, d) * 0.02); s.out = 64
        s.t = nn.TransformerEncoder(nn.TransformerEncoderLayer(d, 4, 4 * d, 0.0, "relu", batch_first=True, norm_first=True), layers) if layers else None
    def forward(s, x):
        b, c = x.shape[:2]
        # [b,c,8,2,4,8,2,4] : cell y, sub y, pixel y, cell x, sub x, pixel x
        x = x.view(b, c, 8, 2, 4, 8, 2, 4).permute(0, 2, 5, 3, 6, 1, 4, 7).reshape(b, 64, 4, c * 16)
        h = F.relu(s.l1(x)).reshape(b, 64, -1)
        h = s.l2(h) + s.pos
        return s.t(h) if s.t is not None else h

class Policy(nn.Module):
    def __init__(s):
        super().__init__()
        d = a.d; cin = 6 if a.cond == "early" else 3
        if a.stem != "state": s.stem = {"cnn": lambda: CNN(cin, d), "vit16": lambda: ViT(cin, d, 16), "vit8": lambda: ViT(cin, d, 8), "merge": lambda: Merge(cin, d), "merge1": lambda: Merge(cin, d, layers=1)}[a.stem]()
        if a.stem == "state":
            s.readout = nn.Sequential(nn.Linear(36, 4 * d), nn.ReLU(), nn.Linear(4 * d, d))
            s.head = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, 4 * d), nn.ReLU(), nn.Linear(4 * d, 2 * BINS)); return
        n = s.stem.out
        s.readout = nn.Linear(n * d, d)
        s.goal = nn.Linear(n * d, d) if a.cond == "goal" else None
        if a.zpath in ("enc", "enc1"):  # the model's posterior (enc1: the last frame only): first and last frame tokens, a summary token, one block
            s.vread = nn.Linear(n * d, d); s.fpos = nn.Parameter(torch.randn(1, 3, d) * 0.02)
            s.etf = nn.TransformerEncoder(nn.TransformerEncoderLayer(d, 4, 4 * d, 0.0, "relu", batch_first=True, norm_first=True), 1)
            s.eln = nn.LayerNorm(d); s.ehead = nn.Linear(d, 2 * a.zdim)
            s.q = nn.Linear(a.zdim, d); s.ln = nn.LayerNorm(d)
        elif a.zpath != "linear":
            s.enc = nn.Sequential(nn.Linear(n * d, d), nn.LayerNorm(d), nn.Linear(d, 4 * d), nn.ReLU(), nn.Linear(4 * d, 2 * a.zdim))
            with torch.no_grad(): s.enc[-1].bias[a.zdim:] = a.logvar0
            s.q = nn.Linear(a.zdim, d); s.ln = nn.LayerNorm(d)
        s.head = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, 4 * d), nn.ReLU(), nn.Linear(4 * d, 2 * BINS))
        s.state = nn.Linear(n * d, 18)
        s.feed = nn.Sequential(nn.Linear(18, 4 * d), nn.ReLU(), nn.Linear(4 * d, d))
    def video_token(s, f):
        tok = s.stem(f); return tok.mean(1) + s.vread(tok.flatten(1))

    def forward(s, x, g, f0=None):
        if a.stem == "state": return s.head(s.readout(torch.cat([x, g], 1))).view(-1, 2, BINS), x
        if a.cond == "early": x = torch.cat([x, g], 1)
        tok = s.stem(x); flat = tok.flatten(1)
        h = s.readout(flat); st = s.state(flat)
        if a.feed: h = h + s.feed(st)
        if a.zpath in ("enc", "enc1"):
            b = x.shape[0]
            frames = [s.video_token(g)] if a.zpath == "enc1" else [s.video_token(f0), s.video_token(g)]
            seq = torch.stack([torch.zeros(b, a.d)] + frames, 1) + s.fpos[:, : 1 + len(frames)]
            mu, lv = s.ehead(s.eln(s.etf(seq))[:, 0]).chunk(2, 1)
            z = mu if not s.training else mu + (0.5 * lv).exp() * torch.randn_like(mu)
            h = s.ln(h + s.q(z))
        elif a.zpath != "linear":
            mu, lv = s.enc(s.stem(g).flatten(1)).chunk(2, 1)
            z = mu if (a.zpath == "gauss_mu" or not s.training) else mu + (0.5 * lv).exp() * torch.randn_like(mu)
            h = s.ln(h + s.q(z)) if a.zpath == "gauss_ln" else h + s.q(z)
        elif s.goal is not None: h = h + s.goal(s.stem(g).flatten(1))
        return s.head(h).view(-1, 2, BINS), st

tr, va = load(a.train), load(a.val)
print(f"train rows {tr[0].shape[0]} steps {len(tr[3])}; val steps {len(va[3])}", flush=True)
model = Policy(); opt = torch.optim.AdamW(model.parameters(), a.lr, weight_decay=1e-3)
print("params", sum(p.numel() for p in model.parameters()))
g = torch.Generator().manual_seed(0)

def batch(D, ix):
    fr, ab, pos, idx = D; r = idx[ix]
    if a.zpath in ("enc", "enc1"): return norm(fr[r[:, 0]]), norm(fr[r[:, 1]]), ab[r[:, 0]], pos[r[:, 0]], norm(fr[r[:, 0] - r[:, 2]])
    if a.stem == "state": return pos[r[:, 0]], pos[r[:, 1]], ab[r[:, 0]], pos[r[:, 0]]
    return norm(fr[r[:, 0]]), norm(fr[r[:, 1]]), ab[r[:, 0]], pos[r[:, 0]]

def nll(D, n=2048, first=False):
    model.eval(); rs = np.random.RandomState(1)
    pool = np.flatnonzero(D[3][:, 2] < 8) if first else np.arange(len(D[3]))
    ix = rs.choice(pool, min(n, len(pool)), replace=False)
    tot = 0.0; se = 0.0
    with torch.no_grad():
        for c in range(0, len(ix), 256):
            x, gl, y, ps, *f0 = batch(D, ix[c:c + 256]); lp, sp = model(x, gl, *f0)
            tot += F.cross_entropy(lp.reshape(-1, BINS), y.reshape(-1), reduction="sum").item()
            se += ((sp - ps) ** 2).mean(1).sum().item()
    model.train(); return tot / len(ix), se / len(ix)

t0 = time.time()
for step in range(1, a.steps + 1):
    lr = a.lr * min(1, step / 100); [pg.__setitem__("lr", lr) for pg in opt.param_groups]
    ix = torch.randint(len(tr[3]), (a.batch // a.seg,), generator=g).numpy()
    if a.seg > 1:  # consecutive steps of one episode share its goal (clipped at its end)
        ends = tr[3][ix, 1]
        ix = np.concatenate([ix + k for k in range(a.seg)])
        ix = np.minimum(ix, len(tr[3]) - 1)
        ix = np.where(tr[3][ix, 1] == np.tile(ends, a.seg), ix, np.tile(ix[: len(ends)], a.seg))
    x, gl, y, ps, *f0 = batch(tr, ix); lp, sp = model(x, gl, *f0)
    loss = F.cross_entropy(lp.reshape(-1, BINS), y.reshape(-1)) * 2 + a.state * ((sp - ps) ** 2).mean()
    opt.zero_grad(); loss.backward(); nn.utils.clip_grad_norm_(model.parameters(), 1.0); opt.step()
    if step % 250 == 0 or step == a.steps:
        (tb, ts), (vb, vs), (fb, _) = nll(tr), nll(va), nll(va, first=True)
        print(f"step {step} {time.time()-t0:.0f}s train BC {tb:.3f} state {ts:.3f} | val BC {vb:.3f} state {vs:.3f} | val first 8 steps {fb:.3f}", flush=True)
