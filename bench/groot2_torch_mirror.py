"""PyTorch mirror of groot's training step, read from the same TOML config, for side-by-side
throughput on the same cores. `groot bench train --peer PYTHON` runs it
alternately with groot's own step; it can also run alone:

    python bench/groot2_torch_mirror.py --config assets/configs/cpu.toml --steps 20

It mirrors core/model and core/train/objective.rs as configured: the conv stem (5x5/2,
3x3/2, 3x3/2, ReLU) or a linear patch embedding, ViT blocks, the video readout or the
spatial mean, the change token, the posterior over `posterior_frames` frames (or the
segment), the separate sentence encoder, pre-fusion (query from z, LayerNorm'd patches,
FiLM, cross-attention, spatial readout), the Transformer-XL decoder with its per-head
relative bias (memory steps back), the per-axis categorical head, L_dem (BC + beta1 KL with
free bits) on the unlabeled segments and L_lab (BC + beta2 alignment NLL, label detached)
on the labeled ones, the global-norm clip and AdamW. Pre-norm blocks with ReLU MLPs,
LayerNorm eps 1e-5, attention as softmax(q k^T / sqrt(d_head) + bias, masked) v, as groot.

What differs: the batch is random tensors (groot renders its frames from simulator
states; `groot bench train` times that separately and leaves it out of segments/s), and
sentences are random word pieces of the lengths groot's sentences have (9-14).
Prints one line: `segments/s=<median>` and the forward / backward / optimiser split.
"""
import argparse, math, statistics, time, tomllib

import torch
import torch.nn as nn
import torch.nn.functional as F

LN_2PI = math.log(2 * math.pi)
VOCAB = 30522


class Attention(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.q, self.k, self.v, self.o = (nn.Linear(d, d) for _ in range(4))
        self.heads = heads

    def split(self, x):
        b, t, d = x.shape
        return x.view(b, t, self.heads, d // self.heads).transpose(1, 2)

    def forward(self, x, context, bias=None, hidden=None):
        b, t, d = x.shape
        q, k, v = self.split(self.q(x)), self.split(self.k(context)), self.split(self.v(context))
        scores = q @ k.transpose(2, 3) / math.sqrt(d // self.heads)
        if bias is not None:
            scores = scores + bias
        if hidden is not None:
            scores = scores.masked_fill(hidden.unsqueeze(1), -1e9)
        out = scores.softmax(-1) @ v
        return self.o(out.transpose(1, 2).reshape(b, t, d))


def attend_one(attn, x, context):
    """groot's one-query attention (core/model/attention.rs, attend_one): with one query per
    row, q.(W_k x + b_k) = x.(W_k^T q) + q.b_k and sum_j a_j (W_v x_j + b_v) = W_v sum_j a_j x_j
    + b_v, so keys and values are never projected. Enabled by --one-query."""
    rows, _, d = x.shape
    h, dh = attn.heads, d // attn.heads
    q = attn.q(x).view(rows, h, dh)
    wk = attn.k.weight.view(h, dh, d)  # torch's Linear weight is [out, in]
    u = torch.einsum("rhc,hci->rhi", q, wk)
    scores = context @ u.transpose(1, 2) + (q * attn.k.bias.view(1, h, dh)).sum(-1).unsqueeze(1)
    weights = (scores / math.sqrt(dh)).softmax(1)  # [rows, n, heads]
    pooled = weights.transpose(1, 2) @ context  # [rows, heads, d]
    wv = attn.v.weight.view(h, dh, d)
    out = torch.einsum("rhi,hci->rhc", pooled, wv).reshape(rows, 1, d) + attn.v.bias
    return attn.o(out)


class Mlp(nn.Module):
    def __init__(self, d_in, d_hidden, d_out):
        super().__init__()
        self.up, self.down = nn.Linear(d_in, d_hidden), nn.Linear(d_hidden, d_out)

    def forward(self, x):
        return self.down(F.relu(self.up(x)))


class Block(nn.Module):
    def __init__(self, d, heads, ratio):
        super().__init__()
        self.norm_attn, self.attn = nn.LayerNorm(d), Attention(d, heads)
        self.norm_mlp, self.mlp = nn.LayerNorm(d), Mlp(d, d * ratio, d)

    def forward(self, x, hidden=None, bias=None):
        h = self.norm_attn(x)
        x = x + self.attn(h, h, bias, hidden)
        return x + self.mlp(self.norm_mlp(x))


class Stack(nn.Module):
    def __init__(self, layers, d, heads, ratio):
        super().__init__()
        self.blocks = nn.ModuleList(Block(d, heads, ratio) for _ in range(layers))
        self.norm = nn.LayerNorm(d)

    def forward(self, x, hidden=None):
        for block in self.blocks:
            x = block(x, hidden)
        return self.norm(x)


def padding_mask(valid):  # [b, t] -> [b, t, t], True where hidden
    return (~valid).unsqueeze(1).expand(-1, valid.shape[1], -1)


class InstructionEncoder(nn.Module):
    def __init__(self, m):
        super().__init__()
        d = m["d_model"]
        max_len = max(m["video_max_len"], m["text_max_len"]) + int(m["change_token"])
        self.markers = nn.Parameter(torch.randn(3, d) * 0.02)
        self.position = nn.Parameter(torch.randn(max_len, d) * 0.02)
        self.summary = nn.Parameter(torch.randn(1, 1, d) * 0.02)
        self.stack = Stack(m["encoder_layers"], d, m["heads"], m["mlp_ratio"])
        self.head = nn.Linear(d, 2 * m["z_dim"])

    def forward(self, tokens, valid, modality):
        b, t, _ = tokens.shape
        x = tokens + self.markers[modality] + self.position[:t]
        x = torch.cat([self.summary.expand(b, -1, -1), x], 1)
        valid = torch.cat([torch.ones(b, 1, dtype=torch.bool), valid], 1)
        mu, log_var = self.head(self.stack(x, padding_mask(valid))[:, 0]).chunk(2, -1)
        return mu, log_var.clamp(-12.0, 8.0)


class Groot(nn.Module):
    def __init__(self, m):
        super().__init__()
        self.m = m
        d, side = m["d_model"], m["image_size"] // m["patch_size"]
        self.patches = side * side
        if m.get("stem", "linear") == "conv":
            w = m["stem_width"]
            self.conv = nn.ModuleList([nn.Conv2d(3, w, 5, 2, 2), nn.Conv2d(w, 2 * w, 3, 2, 1),
                                       nn.Conv2d(2 * w, d, 3, 2, 1)])
        else:
            self.conv, self.embed = None, nn.Linear(3 * m["patch_size"] ** 2, d)
        self.position = nn.Parameter(torch.randn(self.patches, d) * 0.02)
        self.vit = Stack(m["vit_layers"], d, m["heads"], m["mlp_ratio"])
        self.word = nn.Embedding(VOCAB, d)
        self.word_position = nn.Parameter(torch.randn(m["text_max_len"], d) * 0.02)
        self.text = Stack(m["text_layers"], d, m["heads"], m["mlp_ratio"])
        self.encoder = InstructionEncoder(m)
        self.text_encoder = InstructionEncoder(m) if m["separate_text_encoder"] else self.encoder
        self.video_readout = nn.Linear(self.patches * d, d) if m["spatial_video"] else None
        self.query = nn.Linear(m["z_dim"], d)
        self.norm_kv, self.fuse, self.norm_fused = nn.LayerNorm(d), Attention(d, m["heads"]), nn.LayerNorm(d)
        self.spatial = nn.Linear(self.patches * d, d) if m["spatial_readout"] else None
        self.film = nn.ModuleList([nn.Linear(m["z_dim"], d), nn.Linear(m["z_dim"], d)]) if m["film"] else None
        self.decoder = nn.ModuleList(Block(d, m["heads"], m["mlp_ratio"]) for _ in range(m["decoder_layers"]))
        self.rel_bias = nn.ParameterList(nn.Parameter(torch.randn(m["heads"], m["memory"] + 1) * 0.02)
                                         for _ in range(m["decoder_layers"]))
        self.norm_dec = nn.LayerNorm(d)
        self.action = nn.Linear(d, 2 * m["action_bins"])

    def observe(self, frames):  # [f, 3, H, W] -> [f, P, d]
        if self.conv is not None:
            x = frames
            for conv in self.conv:
                x = F.relu(conv(x))
            x = x.flatten(2).transpose(1, 2)
        else:
            p = self.m["patch_size"]
            x = frames.unfold(2, p, p).unfold(3, p, p).permute(0, 2, 3, 4, 5, 1).flatten(1, 2).flatten(2)
            x = self.embed(x)
        return self.vit(x + self.position)

    def video_tokens(self, tokens, batch):
        f = tokens.shape[0]
        x = self.video_readout(tokens.flatten(1)) if self.video_readout is not None else tokens.mean(1)
        return x.view(batch, f // batch, -1)

    def posterior(self, video, valid):
        if self.m["change_token"]:
            video = torch.cat([video[:, -1:] - video[:, :1], video], 1)
            valid = torch.cat([torch.ones(video.shape[0], 1, dtype=torch.bool), valid], 1)
        return self.encoder(video, valid, 0)

    def prior(self, video):
        return self.posterior(video[:, :1], torch.ones(video.shape[0], 1, dtype=torch.bool))

    def encode_text(self, ids, valid):
        words = self.text(self.word(ids) + self.word_position[: ids.shape[1]], padding_mask(valid))
        return self.text_encoder(words, valid, 1)

    def pre_fusion(self, z, tokens):
        b, (f, p, d) = z.shape[0], tokens.shape
        t = f // b
        q = self.query(z).repeat_interleave(t, 0).unsqueeze(1)  # [f, 1, d]
        kv = self.norm_kv(tokens)
        if self.film is not None:
            gamma = self.film[0](z).repeat_interleave(t, 0).unsqueeze(1)
            beta = self.film[1](z).repeat_interleave(t, 0).unsqueeze(1)
            kv = kv + kv * gamma + beta
        x = q + (attend_one(self.fuse, q, kv) if self.m.get("one_query") else self.fuse(q, kv))
        if self.spatial is not None:
            x = x + self.spatial(kv.reshape(f, 1, p * d))
        return self.norm_fused(x.view(b, t, d))

    def policy(self, z, tokens):  # -> log-probabilities [b, t, 2, bins]
        x = self.pre_fusion(z, tokens)
        b, t, _ = x.shape
        memory = self.m["memory"]
        i = torch.arange(t)
        distance = i[:, None] - i[None, :]
        hidden = ((distance < 0) | (distance > memory)).expand(b, t, t)
        index = distance.clamp(0, memory)
        for block, bias in zip(self.decoder, self.rel_bias):
            if memory == 0 and self.m.get("own_step"):
                # groot's memory-0 decoder (core/model/decoder.rs, forward_own_step): each step
                # sees only its own key, so the attention is exactly W_o (W_v h + b_v) + b_o.
                x = x + block.attn.o(block.attn.v(block.norm_attn(x)))
                x = x + block.mlp(block.norm_mlp(x))
            else:
                x = block(x, hidden, bias[:, index].unsqueeze(0))
        logits = self.action(self.norm_dec(x)).view(b, t, 2, -1)
        return logits.log_softmax(-1)


def kl(mu_q, lv_q, mu_p, lv_p):
    return 0.5 * ((lv_q - lv_p).exp() + (mu_q - mu_p) ** 2 / lv_p.exp() - (lv_q - lv_p) - 1).sum(-1)


def expected_nll(mu_o, lv_o, mu_w, lv_w):  # -E_{z ~ N(mu_w, var_w)} log N(z; mu_o, var_o)
    return 0.5 * (lv_o + LN_2PI + ((mu_w - mu_o) ** 2 + lv_w.exp()) / lv_o.exp()).sum(-1)


def loss(model, batch, t):
    frames, actions, ids, valid_ids, eps, labeled = batch
    n, time = actions.shape[:2]
    tokens = model.observe(frames)
    k = model.m["posterior_frames"]
    if k > 0:
        policy_tokens, video = tokens[: n * time], model.video_tokens(tokens[n * time:], n)
    else:
        policy_tokens, video = tokens, model.video_tokens(tokens, n)
    mu_o, lv_o = model.posterior(video, torch.ones(n, video.shape[1], dtype=torch.bool))
    mu_w, lv_w = model.encode_text(ids, valid_ids)
    z_lab = mu_w + (0.5 * lv_w).exp() * eps[:labeled]
    z_dem = mu_o[labeled:] + (0.5 * lv_o[labeled:]).exp() * eps[labeled:]
    align = expected_nll(mu_o[:labeled], lv_o[:labeled], mu_w.detach(), lv_w.detach())
    mu_p, lv_p = model.prior(video[labeled:])
    divergence = kl(mu_o[labeled:], lv_o[labeled:], mu_p, lv_p)
    log_probs = model.policy(torch.cat([z_lab, z_dem]), policy_tokens)
    bc = -log_probs.gather(3, actions.unsqueeze(3)).sum((1, 2, 3))
    total = bc.sum() + t["beta2"] * align.sum() + t["beta1"] * divergence.clamp_min(t["free_bits"]).sum()
    return total / n


def random_batch(m, t, generator):
    n, time, size = t["batch"], t["segment"], m["image_size"]
    frames = torch.randn(n * (time + m["posterior_frames"]), 3, size, size, generator=generator)
    actions = torch.randint(0, m["action_bins"], (n, time, 2), generator=generator)
    labeled = n // 2
    lengths = torch.randint(9, 15, (labeled,), generator=generator)
    ids = torch.randint(0, VOCAB, (labeled, int(lengths.max())), generator=generator)
    valid = torch.arange(ids.shape[1])[None, :] < lengths[:, None]
    eps = torch.randn(n, m["z_dim"], generator=generator)
    return frames, actions, ids, valid, eps, labeled


# torch.profiler's ops grouped into the kinds `groot bench train --profile` prints, tested in
# order on each op's name; each op's self CPU time (its children's left out) is charged.
KINDS = [
    ("allocation", ["aten::empty", "aten::zeros", "aten::resize_", "aten::ones", "aten::full"]),
    ("AdamW", ["AdamW", "_foreach_", "aten::lerp", "aten::addcmul", "aten::addcdiv"]),
    ("conv", ["conv"]),
    ("matmul", ["aten::mm", "aten::bmm", "aten::addmm", "aten::matmul", "aten::linear"]),
    ("softmax", ["softmax"]),
    ("layer norm", ["layer_norm"]),
    ("ReLU / GELU", ["relu", "threshold", "gelu"]),
    ("gather / select / scatter", ["gather", "index", "scatter", "embedding", "select"]),
    ("reshape / permute / copy", ["copy_", "clone", "cat", "view", "reshape", "permute", "transpose",
                                  "contiguous", "expand", "slice", "unfold", "repeat", "chunk",
                                  "split", "aten::t$", "as_strided", "unsqueeze", "flatten", "narrow", "stack"]),
    ("reduction (sum / mean / max)", ["sum", "mean", "max", "norm"]),
    ("elementwise", ["add", "sub", "mul", "div", "exp", "log", "sqrt", "pow", "neg", "clamp",
                     "masked_fill", "where", "rsub", "fill_", "lt", "gt", "ge", "le", "bitwise", "__"]),
    ("autodiff bookkeeping", ["autograd", "Backward", "AccumulateGrad"]),
]


def kind_of(name):
    for kind, fragments in KINDS:
        if any(name == f[:-1] if f.endswith("$") else f in name for f in fragments):
            return kind
    return "other"


def print_kinds(prof):
    totals, names = {}, {}
    for event in prof.key_averages():
        kind = kind_of(event.key)
        totals[kind] = totals.get(kind, 0) + event.self_cpu_time_total
        if kind == "other":
            names[event.key] = names.get(event.key, 0) + event.self_cpu_time_total
    whole = sum(totals.values()) or 1
    print("  whole step, by kind (self CPU time):")
    for kind, us in sorted(totals.items(), key=lambda kv: -kv[1]):
        print(f"    {kind:<38} {100 * us / whole:>5.1f}%")
    for name, us in sorted(names.items(), key=lambda kv: -kv[1])[:4]:
        print(f"      other: {100 * us / whole:>5.1f}% {name}")


def clip_global_norm(params, limit):
    norm = torch.sqrt(sum((p.grad ** 2).sum() for p in params if p.grad is not None))
    if norm > limit:
        for p in params:
            if p.grad is not None:
                p.grad.mul_(limit / norm)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--config", required=True)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--profile", action="store_true", help="print torch.profiler's self time by kind of op")
    p.add_argument("--one-query", action="store_true",
                   help="pre-fusion through groot's one-query rewrite instead of projected keys and values")
    p.add_argument("--own-step", action="store_true",
                   help="with memory 0, the decoder's attention as groot computes it: W_o W_v h")
    p.add_argument("--threads", type=int, default=0, help="torch's intra-op threads (0: its default)")
    a = p.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    with open(a.config, "rb") as f:
        config = tomllib.load(f)
    m, t = config["model"], config["train"]
    m["one_query"] = a.one_query
    m["own_step"] = a.own_step
    torch.manual_seed(0)
    model = Groot(m)
    params = [q for q in model.parameters()]
    opt = torch.optim.AdamW(params, lr=t["lr"], weight_decay=t["weight_decay"], eps=t["epsilon"])
    generator = torch.Generator().manual_seed(0)
    phases = {"forward": [], "backward": [], "optimiser": [], "step": []}

    def step():
        batch = random_batch(m, t, generator)
        start = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        value = loss(model, batch, t)
        forward = time.perf_counter()
        value.backward()
        backward = time.perf_counter()
        clip_global_norm(params, t["clip_norm"])
        opt.step()
        end = time.perf_counter()
        return forward - start, backward - forward, end - backward, end - start

    for _ in range(a.warmup):
        step()
    if a.profile:
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            for _ in range(a.steps):
                step()
        print_kinds(prof)
    for _ in range(a.steps):
        for key, value in zip(phases, step()):
            phases[key].append(value)
    ms = {k: statistics.median(v) * 1e3 for k, v in phases.items()}
    print(f"torch {torch.__version__} threads={torch.get_num_threads()} "
          f"params={sum(q.numel() for q in params) / 1e6:.2f}M "
          f"forward={ms['forward']:.1f}ms backward={ms['backward']:.1f}ms optimiser={ms['optimiser']:.1f}ms "
          f"step={ms['step']:.1f}ms segments/s={t['batch'] / (ms['step'] / 1e3):.2f}")


if __name__ == "__main__":
    main()
