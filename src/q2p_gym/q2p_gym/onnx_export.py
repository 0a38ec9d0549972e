"""A trained MLP policy as an ONNX graph (onnx.helper; no torch): what policy.OnnxPolicy runs.

    model = mlp_policy_onnx(layers, obs_mean, obs_var, squash="tanh")
    onnx.save(model, "policy.onnx")

The graph, input "obs" (batch, n_obs) float32 -> output "action" (batch, n_act) float32:
    z = clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)   # VecNormalize's observation
    z = act_i(z @ W_i + b_i) for each hidden layer, then z @ W_out + b_out
    action = tanh(z) (SAC's squashed mean) or clip(z, -1, 1) (PPO's clipped mean)
    action = clip(action_offset + action_scale * action, -1, 1)   # if given: a residual on a trim
so the deterministic action of stable-baselines3's SAC/PPO MlpPolicy is reproduced exactly up to
float32 rounding (scripts/train_policy.py checks it against the model's predict()).
"""

from __future__ import annotations

import numpy as np

ACTIVATIONS = ("relu", "tanh", "identity")
SQUASH = ("tanh", "clip")
OPSET = 17


def mlp_policy_onnx(layers, obs_mean, obs_var, *, squash: str = "tanh", eps: float = 1e-8, clip_obs: float = 10.0,
                    action_offset=None, action_scale=None, metadata: dict | None = None):
    """layers: [(W (n_in, n_out), b (n_out,), activation)], the last one the output layer
    (activation 'identity'); obs_mean, obs_var: the observation normaliser's (zeros and ones
    for none); action_offset, action_scale (n_out,): the env action is offset + scale * the
    squashed output, clipped to [-1, 1] (a policy trained as a residual on the trim)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if squash not in SQUASH:
        raise ValueError(f"squash {squash!r}: expected one of {SQUASH}")
    mean = np.asarray(obs_mean, dtype=np.float32).ravel()
    scale = (1.0 / np.sqrt(np.asarray(obs_var, dtype=np.float64).ravel() + eps)).astype(np.float32)
    if mean.shape != scale.shape:
        raise ValueError(f"obs_mean {mean.shape} and obs_var {scale.shape}: one value per observation")
    n_obs = mean.size
    inits = [numpy_helper.from_array(mean, "obs_mean"), numpy_helper.from_array(scale, "obs_scale"),
             numpy_helper.from_array(np.float32(-clip_obs), "clip_lo"), numpy_helper.from_array(np.float32(clip_obs), "clip_hi"),
             numpy_helper.from_array(np.float32(-1.0), "one_lo"), numpy_helper.from_array(np.float32(1.0), "one_hi")]
    nodes = [helper.make_node("Sub", ["obs", "obs_mean"], ["centred"]),
             helper.make_node("Mul", ["centred", "obs_scale"], ["scaled"]),
             helper.make_node("Clip", ["scaled", "clip_lo", "clip_hi"], ["z0"])]
    z, n_in = "z0", n_obs
    for i, (w, b, act) in enumerate(layers):
        w = np.asarray(w, dtype=np.float32)
        b = np.asarray(b, dtype=np.float32).ravel()
        if act not in ACTIVATIONS:
            raise ValueError(f"layer {i}: activation {act!r}, expected one of {ACTIVATIONS}")
        if w.shape != (n_in, b.size):
            raise ValueError(f"layer {i}: W {w.shape}, b {b.shape}: expected ({n_in}, n_out) and (n_out,)")
        inits += [numpy_helper.from_array(w, f"W{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes.append(helper.make_node("Gemm", [z, f"W{i}", f"b{i}"], [f"h{i}"]))
        z = f"h{i}"
        if act != "identity":
            nodes.append(helper.make_node("Relu" if act == "relu" else "Tanh", [z], [f"a{i}"]))
            z = f"a{i}"
        n_in = b.size
    residual = action_offset is not None or action_scale is not None
    squashed = "squashed" if residual else "action"
    if squash == "tanh":
        nodes.append(helper.make_node("Tanh", [z], [squashed]))
    else:
        nodes.append(helper.make_node("Clip", [z, "one_lo", "one_hi"], [squashed]))
    if residual:
        offset = np.broadcast_to(np.asarray(0.0 if action_offset is None else action_offset, dtype=np.float32), (n_in,))
        scale_a = np.broadcast_to(np.asarray(1.0 if action_scale is None else action_scale, dtype=np.float32), (n_in,))
        inits += [numpy_helper.from_array(offset.copy(), "action_offset"), numpy_helper.from_array(scale_a.copy(), "action_scale")]
        nodes += [helper.make_node("Mul", [squashed, "action_scale"], ["scaled_action"]),
                  helper.make_node("Add", ["scaled_action", "action_offset"], ["offset_action"]),
                  helper.make_node("Clip", ["offset_action", "one_lo", "one_hi"], ["action"])]
    graph = helper.make_graph(
        nodes, "q2p_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", n_obs])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", n_in])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="q2p_gym")
    model.ir_version = 8  # what onnxruntime 1.30 reads
    for key, value in (metadata or {}).items():
        model.metadata_props.add(key=str(key), value=str(value))
    onnx.checker.check_model(model)
    return model


def reference_forward(layers, obs_mean, obs_var, obs, *, squash: str = "tanh", eps: float = 1e-8, clip_obs: float = 10.0,
                      action_offset=None, action_scale=None):
    """The same function in NumPy (float64): what the tests hold the ONNX graph to."""
    z = np.clip((np.atleast_2d(obs) - obs_mean) / np.sqrt(np.asarray(obs_var) + eps), -clip_obs, clip_obs)
    for w, b, act in layers:
        z = z @ np.asarray(w) + np.asarray(b)
        z = np.maximum(z, 0.0) if act == "relu" else (np.tanh(z) if act == "tanh" else z)
    a = np.tanh(z) if squash == "tanh" else np.clip(z, -1.0, 1.0)
    if action_offset is not None or action_scale is not None:
        a = np.clip((0.0 if action_offset is None else np.asarray(action_offset))
                    + (1.0 if action_scale is None else np.asarray(action_scale)) * a, -1.0, 1.0)
    return a
