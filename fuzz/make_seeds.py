#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets into fuzz/corpus/<target>/ (docs/fuzzing.md).

Every seed is hand-made: valid files of each kind and near-valid ones that stop at one check of
the loader. Run from anywhere; the files are small (the whole corpus is a few tens of kB) and
committed, so this script only needs re-running when a seed is added.
"""
import json
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def put(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# ---- safetensors ----------------------------------------------------------------------------
def safetensors(tensors, metadata=None, header_override=None, pad=True):
    """tensors: list of (name, dtype, shape, values). Returns the file bytes."""
    header, data = {}, b""
    for name, dtype, shape, values in tensors:
        fmt = "<%d%s" % (len(values), "f" if dtype == "F32" else "d")
        blob = struct.pack(fmt, *values)
        header[name] = {"dtype": dtype, "shape": shape,
                        "data_offsets": [len(data), len(data) + len(blob)]}
        data += blob
    if metadata:
        header["__metadata__"] = metadata
    text = header_override if header_override is not None else json.dumps(header)
    if pad:
        text += " " * ((8 - len(text) % 8) % 8)
    return struct.pack("<Q", len(text)) + text.encode() + data


def checkpoint_tensors():
    """A full checkpoint of the fuzz target's model: w (2, 3), b (3), AdamW, EMA."""
    w = [0.5 * i for i in range(6)]
    b = [-1.0, 0.0, 1.0]
    t = [("model.w", "F32", [2, 3], w), ("model.b", "F32", [3], b)]
    for p, v, s in (("w", w, [2, 3]), ("b", b, [3])):
        t.append(("optimizer.%s.exp_avg" % p, "F32", s, [0.01] * len(v)))
        t.append(("optimizer.%s.exp_avg_sq" % p, "F32", s, [0.0001] * len(v)))
        t.append(("ema.%s" % p, "F32", s, v))
    return t


CKPT_META = {"optimizer.kind": "adamw", "optimizer.step": "5", "optimizer.lr": "0.001",
             "ema.num_updates": "5", "step": "5"}

put("safetensors", "checkpoint.safetensors", safetensors(checkpoint_tensors(), CKPT_META))
put("safetensors", "params.safetensors",
    safetensors([("w", "F32", [2, 3], [1, 2, 3, 4, 5, 6]), ("b", "F32", [3], [0, 0, 0])],
                {"arch": "mlp"}))
put("safetensors", "f64_scalar_empty.safetensors",
    safetensors([("s", "F64", [], [3.25]), ("empty", "F64", [0, 5], []),
                 ("r4", "F32", [1, 2, 1, 2], [1, 2, 3, 4])]))
put("safetensors", "no_tensors.safetensors", safetensors([], {"note": "only metadata"}))
put("safetensors", "lr_nan.safetensors",
    safetensors(checkpoint_tensors(), dict(CKPT_META, **{"optimizer.lr": "nan"})))
put("safetensors", "overflow_shape.safetensors", safetensors(
    [], header_override='{"w":{"dtype":"F32","shape":[4611686018427387904,4],'
                        '"data_offsets":[0,0]}}'))
put("safetensors", "float_dim.safetensors", safetensors(
    [], header_override='{"w":{"dtype":"F32","shape":[1e30],"data_offsets":[0,0]}}'))
put("safetensors", "hole.safetensors", safetensors(
    [], header_override='{"a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}}') + b"\0" * 8)
put("safetensors", "bf16.safetensors", safetensors(
    [], header_override='{"a":{"dtype":"BF16","shape":[2],"data_offsets":[0,4]}}') + b"\0" * 4)
good = safetensors([("w", "F32", [4], [1, 2, 3, 4])])
put("safetensors", "truncated.safetensors", good[:-3])
put("safetensors", "huge_header_length.safetensors", struct.pack("<Q", 1 << 40) + b"{}")

# ---- run config.json ------------------------------------------------------------------------
TRAIN = {
    "method": "baseline", "integrator": "euler", "norm": "minmax", "symaug_mode": "online",
    "equivreg_lambda": 1.0, "equivnet_arch": "average", "obs_horizon": 2, "pred_horizon": 4,
    "action_horizon": 2, "arch": "mlp", "width": 16, "depth": 2, "time_dim": 8,
    "time_scale": 100.0, "film": False, "output": "clean", "act": "silu",
    "time_sampling": "uniform", "integration_steps": 4, "norm_symmetric": True,
    "val_fraction": 0.1, "only_successful": True, "steps": 200, "batch_size": 64, "lr": 0.001,
    "weight_decay": 1e-06, "beta1": 0.9, "beta2": 0.999, "warmup_steps": 20, "min_lr": 0.0,
    "grad_clip": 1.0, "ema_power": 0.75, "ema_max_decay": 0.999, "seed": 0, "threads": 1,
    "log_every": 50, "val_every": 0, "checkpoint_every": 200, "budget": "smoke"}


def run_config(train, obs=3, act=2, obs_perm=None, obs_sign=None):
    obs_perm = obs_perm if obs_perm is not None else [1, 0, 2][:obs]
    obs_sign = obs_sign if obs_sign is not None else [1, 1, -1][:obs]
    return {
        "format": "symflow-run", "train": train, "task": "toy_reach", "variant": "default",
        "obs_names": ["x", "y", "z"][:obs], "act_names": ["vx", "vy"][:act],
        "obs_reflection": {"perm": obs_perm, "sign": obs_sign},
        "act_reflection": {"perm": [1, 0][:act], "sign": [1, 1][:act]},
        "obs_norm": {"offset": [0.0] * obs, "scale": [1.0] * obs},
        "act_norm": {"offset": [0.5] * act, "scale": [2.0] * act},
    }


def cfg(name, obj):
    put("config", name, json.dumps(obj, indent=1))


cfg("mlp_baseline.json", run_config(TRAIN))
cfg("mlp_equivnet_emlp.json", run_config(dict(TRAIN, method="equivnet", equivnet_arch="emlp")))
cfg("mlp_equivnet_average.json", run_config(dict(TRAIN, method="equivnet")))
cfg("transformer_etransformer.json", run_config(dict(
    TRAIN, method="equivnet", arch="transformer", equivnet_arch="etransformer", tf_width=8,
    tf_layers=1, heads=2)))
cfg("symaug_film_rk4.json", run_config(dict(
    TRAIN, method="symaug", film=True, integrator="rk4", symaug_mode="offline",
    time_sampling="beta")))
cfg("train_only.json", dict(TRAIN, method="equivreg", equivreg_lambda=0.5))
cfg("width_float.json", run_config(dict(TRAIN, width=1e30)))
put("config", "lr_huge.json", json.dumps(run_config(TRAIN)).replace('"lr": 0.001', '"lr": 1e400'))
cfg("not_involution.json", run_config(dict(TRAIN, method="equivnet"), obs_perm=[1, 2, 0],
                                      obs_sign=[1, 1, 1]))
# Found by the fuzzer (a float beyond int as a point index: undefined behaviour in get<int>).
put("config", "perm_float.json", json.dumps(run_config(TRAIN)).replace(
    '"act_reflection": {"perm": [1, 0]', '"act_reflection": {"perm": [1, 1.8446744073709552e20]'))
cfg("names_mismatch.json", dict(run_config(TRAIN), obs_names=["x", "y"]))
cfg("unknown_field.json", run_config(dict(TRAIN, widht=16)))
put("config", "truncated.json", json.dumps(run_config(TRAIN))[:200])

# ---- representation syntax (byte 0 picks the group, see rep_syntax_fuzz.cc) ---------------
SPECS = [
    (0, "obs+trivial^8"), (0, "act*sign+regular^4"), (0, "(obs*act)^2"), (1, "regular^3+irrep1"),
    (2, "regular^4+trivial^2"), (2, "(defining*irrep4)^2+irrep3"), (2, "irrep99999999999"),
    (3, "defining+regular"), (4, "std*std+sign"), (5, "irrep2^2+defining"),
    (6, "regular+trivial*regular"), (7, "defining*defining+irrep1"), (2, "regular^99999999"),
    (2, "((regular))"), (0, "regular^"), (0, "regular+(trivial"),
]
for i, (g, spec) in enumerate(SPECS):
    put("rep_syntax", "spec%02d" % i, bytes([g]) + spec.encode())

# ---- commutant JSON (symflow commutant --json) --------------------------------------------
REP_JSON = [
    {"group": {"name": "C2", "permutations": [[1, 0]]},
     "reps": {"obs": {"signed_perms": [{"perm": [2, 3, 0, 1, 4], "sign": [1, -1, 1, -1, -1]}]},
              "act": {"signed_perms": [{"perm": [1, 0, 2], "sign": [1, 1, -1]}]},
              "hid": "regular^8"},
     "in": "obs+trivial^8", "out": "act", "method": "all"},
    {"group": "D4", "in": "regular^2+irrep4", "out": "regular", "method": "sparse"},
    {"group": {"matrices": [[[0, -1], [1, 0]], [[1, 0], [0, -1]]]},
     "reps": {"R": {"matrices": [[[0, -1], [1, 0]], [[1, 0], [0, -1]]]}},
     "in": "R+trivial", "out": "defining"},
    {"group": {"permutations": [[1, 2, 0], [1, 0, 2]]}, "reps": {"s": "defining*sign"},
     "in": "regular", "out": "s"},
    {"group": "C2", "reps": {"R": {"matrices": [[[0, 1], [1, 0, 7, 7, 7]]]}}, "in": "R",
     "out": "R"},
    {"group": "C2", "reps": {"x": {"signed_perms": [{"perm": [1, "0"]}]}}, "in": "x",
     "out": "x"},
    {"group": "C2", "reps": {"x": {"signed_perms": [{"perm": [1, 0], "sign": [257, 1]}]}},
     "in": "x", "out": "x"},
    {"group": {"permutations": [[1e30, 0]]}, "in": "regular", "out": "regular"},
    {"group": "S9", "in": "regular", "out": "regular"},
]
for i, spec in enumerate(REP_JSON):
    put("rep_json", "spec%02d.json" % i, json.dumps(spec))

# ---- dataset generator (the bytes drive the generator of dataset_fuzz.cc) -----------------
put("dataset", "valid_empty_input", b"")
put("dataset", "valid_two_demos", bytes([0] * 64))
put("dataset", "mixed", bytes(range(0, 256, 7)))
put("dataset", "wrong_end", bytes([0] * 32 + [255] * 8))
