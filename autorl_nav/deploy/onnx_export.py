"""A saved actor as an ONNX model: obs (batch, obs_dim) float32 -> action (batch, 2) (v [m/s], omega [rad/s]).

The graph is the NumpyActor's: scale, ReLU layers, a tanh head mapped to the action bounds. The policy's
config and meta travel in the model's metadata (`autorl_nav.config`, `autorl_nav.meta`, JSON). Needs the onnx
package (`pip install "autorl-nav[deploy]"`), imported only when exporting.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from autorl_nav.files import replace_file
from autorl_nav.policies.saved import NumpyActor, load_policy

OPSET = 17


def actor_model(actor: NumpyActor):
    """The onnx ModelProto of an actor (checked by onnx.checker)."""
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:
        raise ValueError("exporting to ONNX needs the onnx package: pip install \"autorl-nav[deploy]\"") from None
    inits, nodes = [], []

    def const(name: str, value) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, np.float32), name))
        return name

    x = "obs"
    nodes.append(helper.make_node("Mul", [x, const("obs_scale", actor.obs_scale)], ["scaled"]))
    x = "scaled"
    for i, (w, b) in enumerate(actor.layers):
        nodes.append(helper.make_node("MatMul", [x, const(f"w{i}", w)], [f"matmul{i}"]))
        nodes.append(helper.make_node("Add", [f"matmul{i}", const(f"b{i}", b)], [f"pre{i}"]))
        nodes.append(helper.make_node("Tanh" if i == len(actor.layers) - 1 else "Relu", [f"pre{i}"], [f"h{i}"]))
        x = f"h{i}"
    half = 0.5 * (actor.action_high - actor.action_low)
    nodes.append(helper.make_node("Mul", [x, const("half_range", half)], ["spread"]))
    nodes.append(helper.make_node("Add", ["spread", const("mid", actor.action_low + half)], ["action"]))
    graph = helper.make_graph(nodes, "autorl_nav_actor",
                              [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", actor.obs_dim])],
                              [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", 2])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="autorl-nav")
    helper.set_model_props(model, {"autorl_nav.config": json.dumps(actor.config),
                                   "autorl_nav.meta": json.dumps(actor.meta)})
    onnx.checker.check_model(model)
    return model


def export_onnx(policy: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Write the saved policy at `policy` as ONNX to out (whole: a temporary file, then a rename)."""
    model = actor_model(load_policy(policy))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    replace_file(out, model.SerializeToString())
    return out
