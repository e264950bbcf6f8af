"""Builds the ONNX fixtures of navfi-nn's import tests and their expected outputs.

    python -m venv /tmp/onnx && /tmp/onnx/bin/pip install onnx onnxruntime numpy
    /tmp/onnx/bin/python crates/navfi-nn/tests/onnx/make_fixtures.py

Models are built with onnx.helper (no training framework needed), opset 13, random weights
from a fixed seed; onnxruntime computes each model's outputs on fixed inputs, written beside
it as NAME.json ({"input": name, "inputs": [...], "outputs": [...]}, each a flat list), so the
Rust tests need no Python. Re-running it rewrites the same files.
"""

import json
import pathlib

import numpy as np
import onnx
import onnxruntime
from onnx import TensorProto, helper, numpy_helper

HERE = pathlib.Path(__file__).resolve().parent
RNG = np.random.default_rng(2026)


def weight(name, *shape, scale=0.5):
    return numpy_helper.from_array(RNG.uniform(-scale, scale, shape).astype(np.float32), name)


def save(name, graph, input_shape, cases=5, check=True, outputs=True):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="navfi fixtures")
    model.ir_version = 8
    if check:
        onnx.checker.check_model(model)
    onnx.save(model, HERE / f"{name}.onnx")
    if not check or not outputs:
        return
    session = onnxruntime.InferenceSession(str(HERE / f"{name}.onnx"), providers=["CPUExecutionProvider"])
    input_name = session.get_inputs()[0].name
    inputs, outputs = [], []
    for _ in range(cases):
        x = RNG.uniform(-1, 1, input_shape).astype(np.float32)
        (y,) = session.run(None, {input_name: x})
        inputs.append([float(v) for v in x.reshape(-1)])
        outputs.append([float(v) for v in np.asarray(y, dtype=np.float32).reshape(-1)])
    (HERE / f"{name}.json").write_text(json.dumps({"input": input_name, "inputs": inputs, "outputs": outputs}) + "\n")


def mlp():
    nodes = [
        helper.make_node("Gemm", ["obs", "fc1.weight", "fc1.bias"], ["fc1"], transB=1),
        helper.make_node("Relu", ["fc1"], ["relu1"]),
        helper.make_node("Gemm", ["relu1", "fc2.weight", "fc2.bias"], ["q"], transB=1),
    ]
    graph = helper.make_graph(
        nodes, "mlp",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", 6])],
        [helper.make_tensor_value_info("q", TensorProto.FLOAT, ["batch", 4])],
        [weight("fc1.weight", 16, 6), weight("fc1.bias", 16), weight("fc2.weight", 4, 16), weight("fc2.bias", 4)],
    )
    save("mlp", graph, (1, 6))


def cnn():
    nodes = [
        helper.make_node("Conv", ["image", "conv1.weight", "conv1.bias"], ["conv1"], pads=[1, 1, 1, 1], strides=[1, 1], kernel_shape=[3, 3]),
        helper.make_node("Relu", ["conv1"], ["relu1"]),
        helper.make_node("MaxPool", ["relu1"], ["pool1"], kernel_shape=[2, 2], strides=[2, 2]),
        helper.make_node("Conv", ["pool1", "conv2.weight", "conv2.bias"], ["conv2"], pads=[0, 0, 1, 1], strides=[2, 2]),
        helper.make_node("LeakyRelu", ["conv2"], ["leaky2"], alpha=0.1),
        helper.make_node("AveragePool", ["leaky2"], ["pool2"], kernel_shape=[2, 2], strides=[1, 1]),
        helper.make_node("Flatten", ["pool2"], ["flat"], axis=1),
        helper.make_node("Gemm", ["flat", "fc1.weight", "fc1.bias"], ["fc1"], transB=1),
        helper.make_node("Tanh", ["fc1"], ["tanh1"]),
        helper.make_node("Gemm", ["tanh1", "fc2.weight", "fc2.bias"], ["fc2"], transB=1),
        helper.make_node("Softmax", ["fc2"], ["actions"], axis=-1),
    ]
    # 20x20 -> conv1 20x20 -> pool 10x10 -> conv2 (3x3, stride 2, pads bottom/right) 5x5
    # -> avgpool 4x4 -> 6*16 = 96.
    graph = helper.make_graph(
        nodes, "cnn",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 20, 20])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, 5])],
        [
            weight("conv1.weight", 4, 3, 3, 3), weight("conv1.bias", 4),
            weight("conv2.weight", 6, 4, 3, 3), weight("conv2.bias", 6),
            weight("fc1.weight", 12, 96, scale=0.2), weight("fc1.bias", 12),
            weight("fc2.weight", 5, 12), weight("fc2.bias", 5),
        ],
    )
    save("cnn", graph, (1, 3, 20, 20), cases=2)


def matmul():
    shape = numpy_helper.from_array(np.array([1, -1], dtype=np.int64), "flat_shape")
    nodes = [
        helper.make_node("MatMul", ["x", "w"], ["xw"]),
        helper.make_node("Add", ["xw", "b"], ["z"]),
        helper.make_node("Sigmoid", ["z"], ["s"]),
        helper.make_node("Reshape", ["s", "flat_shape"], ["r"]),
        helper.make_node("Identity", ["r"], ["y"]),
    ]
    graph = helper.make_graph(
        nodes, "matmul",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 5])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 7])],
        [weight("w", 5, 7), weight("b", 7), shape],
    )
    save("matmul", graph, (1, 5))


def drone():
    """A small policy of the drone's observation (1 x 3 x 103 x 103) to its 25 actions."""
    nodes = [
        helper.make_node("Conv", ["observation", "conv1.weight", "conv1.bias"], ["conv1"], strides=[4, 4], kernel_shape=[7, 7]),
        helper.make_node("Relu", ["conv1"], ["relu1"]),
        helper.make_node("MaxPool", ["relu1"], ["pool1"], kernel_shape=[3, 3], strides=[3, 3]),
        helper.make_node("Flatten", ["pool1"], ["flat"]),
        helper.make_node("Gemm", ["flat", "fc1.weight", "fc1.bias"], ["fc1"], transB=1),
        helper.make_node("Relu", ["fc1"], ["relu2"]),
        helper.make_node("Gemm", ["relu2", "fc2.weight", "fc2.bias"], ["actions"], transB=1),
    ]
    # 103 -> conv (7, stride 4) 25 -> pool (3, stride 3) 8: 4 * 8 * 8 = 256.
    graph = helper.make_graph(
        nodes, "drone",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, [1, 3, 103, 103])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, 25])],
        [
            weight("conv1.weight", 4, 3, 7, 7, scale=0.1), weight("conv1.bias", 4),
            weight("fc1.weight", 32, 256, scale=0.1), weight("fc1.bias", 32),
            weight("fc2.weight", 25, 32), weight("fc2.bias", 25),
        ],
    )
    # Flown by the tests, not compared (its input alone is 32k values).
    save("drone", graph, (1, 3, 103, 103), outputs=False)


def grid_map(name):
    """A shipped Grid World map's cells (rows of S, G, H, .), comments dropped."""
    text = (HERE.parents[3] / "maps" / f"{name}.txt").read_text()
    return [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#")]


def grid_q_values(rows, discount=0.9, sweeps=100):
    """Q(s, a) of a Grid World map by value iteration: +1 into the goal, -1 into hell (both
    end the episode), 0 elsewhere, a move off the grid stays; actions up, down, left, right
    (navfi's order). Terminal states' values are 0."""
    n, m = len(rows), len(rows[0])
    moves = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    value = np.zeros((n, m))
    q = np.zeros((n * m, 4))
    for _ in range(sweeps):
        for r in range(n):
            for c in range(m):
                if rows[r][c] in "GH":
                    continue
                for a, (dr, dc) in enumerate(moves):
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < n and 0 <= cc < m):
                        rr, cc = r, c
                    cell = rows[rr][cc]
                    q[r * m + c, a] = 1.0 if cell == "G" else -1.0 if cell == "H" else discount * value[rr, cc]
                value[r, c] = q[r * m + c].max()
    return q


def grid():
    """A Grid World policy of the middle map taking the state one-hot (25 inputs): a hidden
    layer that passes the state through (identity weights, ReLU) and an output layer holding
    the map's Q-values by value iteration, so its greedy rollout is a shortest safe path."""
    q = grid_q_values(grid_map("middle"))
    cells = q.shape[0]
    nodes = [
        helper.make_node("Gemm", ["state", "fc1.weight", "fc1.bias"], ["fc1"], transB=1),
        helper.make_node("Relu", ["fc1"], ["relu1"]),
        helper.make_node("Gemm", ["relu1", "fc2.weight", "fc2.bias"], ["q"], transB=1),
    ]
    graph = helper.make_graph(
        nodes, "grid",
        [helper.make_tensor_value_info("state", TensorProto.FLOAT, ["batch", cells])],
        [helper.make_tensor_value_info("q", TensorProto.FLOAT, ["batch", 4])],
        [
            numpy_helper.from_array(np.eye(cells, dtype=np.float32), "fc1.weight"),
            numpy_helper.from_array(np.zeros(cells, dtype=np.float32), "fc1.bias"),
            numpy_helper.from_array(q.T.astype(np.float32), "fc2.weight"),
            numpy_helper.from_array(np.zeros(4, dtype=np.float32), "fc2.bias"),
        ],
    )
    save("grid", graph, (1, cells), outputs=False)


def grid_coordinates():
    """A Grid World policy taking (row, col): Q = W (row, col) + b with Q(down) = 4 - row and
    Q(right) = 0.5, up and left -10, so it goes down to row 4, then right."""
    w = np.array([[0, 0], [-1, 0], [0, 0], [0, 0]], dtype=np.float32)
    b = np.array([-10, 4, -10, 0.5], dtype=np.float32)
    nodes = [helper.make_node("Gemm", ["position", "w", "b"], ["q"], transB=1)]
    graph = helper.make_graph(
        nodes, "grid_coordinates",
        [helper.make_tensor_value_info("position", TensorProto.FLOAT, [1, 2])],
        [helper.make_tensor_value_info("q", TensorProto.FLOAT, [1, 4])],
        [numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")],
    )
    save("grid_coordinates", graph, (1, 2), outputs=False)


def unsupported():
    nodes = [
        helper.make_node("Gemm", ["x", "w", "b"], ["h"], transB=1),
        helper.make_node("Erf", ["h"], ["e"]),
        helper.make_node("Selu", ["e"], ["y"]),
    ]
    graph = helper.make_graph(
        nodes, "unsupported",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 2])],
        [weight("w", 2, 3), weight("b", 2)],
    )
    save("unsupported", graph, (1, 3), check=False)


if __name__ == "__main__":
    mlp()
    cnn()
    matmul()
    unsupported()
    drone()
    grid()
    grid_coordinates()
    print("wrote", sorted(p.name for p in HERE.iterdir() if p.suffix in (".onnx", ".json")))
