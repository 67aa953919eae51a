"""Makes the test model libraries of this directory (reference §5.7) and their oracle vectors.

    python tests/data/models/make.py [FECHNER_BIN]     (numpy, onnx, onnxruntime)
    python tests/data/models/make.py --verify          (onnxruntime on the committed files)

Writes, beside this script:

- ``mlp.onnx`` / ``mlp.json``: an MLP 8 → 64 → 64 → 4·32 with seeded random weights (the
  benchmark network), output ``values`` of shape [N, 128] (p = 4 policies, m = 32 heads) and
  ``actions`` scores [N, 4, 3] whose largest is the policy's action.
- ``qheads.onnx`` / ``qheads.json``: Q-heads, ``heads: actions``: observation 2 → values
  [N, 3, 16], one row per action.
- ``onehot-table.json``: a Laplace-only tabular library, the gridworld ``tests/data/slippery.mdp.json``
  built by ``fechner build --no-timelines --gammas 32 --horizon 256`` with its values rounded to
  f32; and ``onehot.onnx`` / ``onehot.json``: a network linear in one-hot observations whose
  weights are that library's samples (values [N, p, m], actions [N, p] as int64, −1 where a
  policy takes none), so that it must decide as the table does.
- ``oracle/*.json``: each network's outputs for fixed inputs, computed by onnxruntime (not by
  fechner): the vectors ``tests/it/models.rs`` holds tract's outputs to.
- ``bad/nonfinite.onnx`` / ``bad/nonfinite.json``: a network whose output is −∞ (refused on load).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]


def default_grid(m: int, h: int) -> list[float]:
    """The default grid of a library (reference §6.1): σ log-spaced over [1/(4H), 4]."""
    sigma = np.exp(np.linspace(np.log(4.0), np.log(1.0 / (4 * h)), m))
    return sorted(np.exp(-sigma).tolist())


def save(model: onnx.ModelProto, path: Path) -> None:
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def dense(name: str, x: str, w: np.ndarray, b: np.ndarray, out: str, nodes: list, inits: list) -> None:
    inits.append(numpy_helper.from_array(w.astype(np.float32), f"{name}_w"))
    inits.append(numpy_helper.from_array(b.astype(np.float32), f"{name}_b"))
    nodes.append(helper.make_node("MatMul", [x, f"{name}_w"], [f"{name}_mm"]))
    nodes.append(helper.make_node("Add", [f"{name}_mm", f"{name}_b"], [out]))


def graph(nodes, name, inputs, outputs, inits) -> onnx.ModelProto:
    g = helper.make_graph(nodes, name, inputs, outputs, inits)
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)], producer_name="fechner tests/data/models/make.py")


def mlp() -> None:
    rng = np.random.default_rng(7)
    d, hidden, p, m, a = 8, 64, 4, 32, 3
    nodes: list = []
    inits: list = []
    dense("l1", "obs", rng.normal(0, 1 / np.sqrt(d), (d, hidden)), rng.normal(0, 0.1, hidden), "h1p", nodes, inits)
    nodes.append(helper.make_node("Relu", ["h1p"], ["h1"]))
    dense("l2", "h1", rng.normal(0, 1 / np.sqrt(hidden), (hidden, hidden)), rng.normal(0, 0.1, hidden), "h2p", nodes, inits)
    nodes.append(helper.make_node("Relu", ["h2p"], ["h2"]))
    dense("l3", "h2", rng.normal(0, 1 / np.sqrt(hidden), (hidden, p * m)), rng.normal(0, 0.1, p * m), "values", nodes, inits)
    dense("la", "h2", rng.normal(0, 1, (hidden, p * a)), np.zeros(p * a), "scores", nodes, inits)
    inits.append(numpy_helper.from_array(np.array([-1, p, a], dtype=np.int64), "shape_a"))
    nodes.append(helper.make_node("Reshape", ["scores", "shape_a"], ["actions"]))
    model = graph(
        nodes,
        "mlp",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", d])],
        [
            helper.make_tensor_value_info("values", TensorProto.FLOAT, ["N", p * m]),
            helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["N", p, a]),
        ],
        inits,
    )
    save(model, HERE / "mlp.onnx")
    manifest = {
        "format": "fechner.model/v1",
        "name": "mlp",
        "description": "an MLP 8 -> 64 -> 64 -> 4x32 with seeded random weights (tests/data/models/make.py)",
        "onnx": "mlp.onnx",
        "input": "obs",
        "observation_size": d,
        "values": "values",
        "heads": "policies",
        "actions": "actions",
        "policies": [f"p{i}" for i in range(p)],
        "action_names": ["left", "stay", "right"],
        "gammas": default_grid(m, 256),
        "precision": 1e-5,
        "horizon": 256,
        "defaults": {"k": 3},
    }
    write_json(HERE / "mlp.json", manifest)
    inputs = np.concatenate(
        [np.zeros((1, d)), np.ones((1, d)), np.linspace(-2, 2, 3 * d).reshape(3, d), rng.normal(0, 1, (3, d))]
    ).astype(np.float32)
    oracle("mlp", inputs)


def qheads() -> None:
    rng = np.random.default_rng(11)
    d, p, m = 2, 3, 16
    nodes: list = []
    inits: list = []
    dense("q", "obs", rng.normal(0, 1, (d, p * m)), rng.uniform(0, 1, p * m), "flat", nodes, inits)
    inits.append(numpy_helper.from_array(np.array([-1, p, m], dtype=np.int64), "shape_v"))
    nodes.append(helper.make_node("Reshape", ["flat", "shape_v"], ["q"]))
    model = graph(
        nodes,
        "qheads",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", d])],
        [helper.make_tensor_value_info("q", TensorProto.FLOAT, ["N", p, m])],
        inits,
    )
    save(model, HERE / "qheads.onnx")
    write_json(
        HERE / "qheads.json",
        {
            "format": "fechner.model/v1",
            "name": "qheads",
            "description": "Q-heads: one row of 16 heads per action, linear in a 2-number observation",
            "onnx": "qheads.onnx",
            "input": "obs",
            "observation_size": d,
            "values": "q",
            "heads": "actions",
            "action_names": ["west", "wait", "east"],
            "gammas": default_grid(m, 64),
            "precision": 1e-4,
            "horizon": 64,
        },
    )
    oracle("qheads", rng.normal(0, 1, (4, d)).astype(np.float32))


def onehot(fechner_bin: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "table.json"
        subprocess.run(
            [fechner_bin, "build", str(REPO / "tests/data/slippery.mdp.json"), "-o", str(out),
             "--no-timelines", "--gammas", "32", "--horizon", "256", "--k", "5"],
            check=True,
        )
        table = json.loads(out.read_text())
    values = np.asarray(table["values"], dtype=np.float32)  # [p, n, m], rounded to f32
    table["values"] = values.astype(np.float64).tolist()
    table["name"] = "onehot-table"
    table["description"] = "slippery.mdp.json, Laplace-only, values rounded to f32: the table onehot.onnx encodes"
    table["defaults"]["precision"] = 1e-6
    write_json(HERE / "onehot-table.json", table)
    p, n, m = values.shape
    w = values.transpose(1, 0, 2).reshape(n, p * m)  # row s: every policy's heads at state s
    acts = np.array([[-1 if a is None else a for a in pol["actions"]] for pol in table["policies"]], dtype=np.float32).T
    nodes: list = []
    inits = [
        numpy_helper.from_array(w, "w"),
        numpy_helper.from_array(acts, "a"),
        numpy_helper.from_array(np.array([-1, p, m], dtype=np.int64), "shape_v"),
    ]
    nodes.append(helper.make_node("MatMul", ["obs", "w"], ["flat"]))
    nodes.append(helper.make_node("Reshape", ["flat", "shape_v"], ["values"]))
    nodes.append(helper.make_node("MatMul", ["obs", "a"], ["af"]))
    nodes.append(helper.make_node("Round", ["af"], ["ar"]))
    nodes.append(helper.make_node("Cast", ["ar"], ["actions"], to=TensorProto.INT64))
    model = graph(
        nodes,
        "onehot",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", n])],
        [
            helper.make_tensor_value_info("values", TensorProto.FLOAT, ["N", p, m]),
            helper.make_tensor_value_info("actions", TensorProto.INT64, ["N", p]),
        ],
        inits,
    )
    save(model, HERE / "onehot.onnx")
    write_json(
        HERE / "onehot.json",
        {
            "format": "fechner.model/v1",
            "name": "onehot",
            "description": "linear in one-hot observations of onehot-table's states; its weights are that library's samples",
            "onnx": "onehot.onnx",
            "input": "obs",
            "observation_size": n,
            "values": "values",
            "heads": "policies",
            "actions": "actions",
            "policies": [pol["name"] for pol in table["policies"]],
            "action_names": table["actions"],
            "gammas": table["gammas"],
            "precision": 1e-6,
            "horizon": 256,
            "defaults": {"k": 5},
        },
    )
    oracle("onehot", np.eye(n, dtype=np.float32)[[0, 1, n // 2, n - 1]])


def nonfinite() -> None:
    (HERE / "bad").mkdir(exist_ok=True)
    inits = [numpy_helper.from_array(np.zeros((2, 16), dtype=np.float32), "w")]
    nodes = [helper.make_node("MatMul", ["obs", "w"], ["z"]), helper.make_node("Log", ["z"], ["values"])]
    model = graph(
        nodes,
        "nonfinite",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", 2])],
        [helper.make_tensor_value_info("values", TensorProto.FLOAT, ["N", 16])],
        inits,
    )
    save(model, HERE / "bad" / "nonfinite.onnx")
    write_json(
        HERE / "bad" / "nonfinite.json",
        {
            "format": "fechner.model/v1",
            "onnx": "nonfinite.onnx",
            "input": "obs",
            "observation_size": 2,
            "values": "values",
            "heads": "policies",
            "policies": ["only"],
            "gammas": default_grid(16, 64),
            "precision": 1e-3,
            "horizon": 64,
        },
    )


def oracle(name: str, inputs: np.ndarray) -> None:
    """onnxruntime's outputs for ``inputs``: the vectors tract is compared with."""
    session = ort.InferenceSession(str(HERE / f"{name}.onnx"), providers=["CPUExecutionProvider"])
    names = [o.name for o in session.get_outputs()]
    outputs = session.run(names, {session.get_inputs()[0].name: inputs})
    (HERE / "oracle").mkdir(exist_ok=True)
    write_json(
        HERE / "oracle" / f"{name}.json",
        {
            "source": f"onnxruntime {ort.__version__} (CPUExecutionProvider) on {name}.onnx, by tests/data/models/make.py",
            "inputs": inputs.astype(np.float64).tolist(),
            "outputs": {n: {"shape": list(o.shape), "data": o.astype(np.float64).ravel().tolist()} for n, o in zip(names, outputs)},
        },
    )


def write_json(path: Path, doc: object) -> None:
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")


def verify() -> None:
    """Runs onnxruntime on the committed networks and oracle inputs and checks that it gives
    the committed outputs: the vectors are onnxruntime's."""
    for path in sorted((HERE / "oracle").glob("*.json")):
        doc = json.loads(path.read_text())
        session = ort.InferenceSession(str(HERE / f"{path.stem}.onnx"), providers=["CPUExecutionProvider"])
        names = [o.name for o in session.get_outputs()]
        inputs = np.asarray(doc["inputs"], dtype=np.float32)
        for name, got in zip(names, session.run(names, {session.get_inputs()[0].name: inputs})):
            want = np.asarray(doc["outputs"][name]["data"]).reshape(doc["outputs"][name]["shape"])
            if not np.allclose(got.astype(np.float64), want, rtol=1e-6, atol=1e-6):
                sys.exit(f"{path.name}: {name} differs from onnxruntime's outputs")
        print(f"{path.name}: onnxruntime {ort.__version__} gives the committed outputs")


def main() -> None:
    if sys.argv[1:] == ["--verify"]:
        verify()
        return
    fechner_bin = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("FECHNER_BIN", str(REPO / "target/release/fechner"))
    mlp()
    qheads()
    onehot(fechner_bin)
    nonfinite()
    print("wrote", ", ".join(sorted(p.name for p in HERE.glob("*.onnx"))))


if __name__ == "__main__":
    main()
