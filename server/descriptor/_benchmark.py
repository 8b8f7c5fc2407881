"""Speed of the descriptor graphs (a benchmark, not a test).

Measured in one process on one machine:

- ``ratio``: time of ``gram_loss_grad`` (forward + Gram + adjoint) divided by
  the time of ``gram`` (forward + Gram), same tiles; goal at most 2.3.
- ``efficiency``: achieved GFLOP/s of ``gram_loss_grad`` divided by the
  GFLOP/s of one plain 3 x 3 convolution (256 -> 256 channels on the tiles'
  pool2 grid, the size of the network's conv3 layers); goal at least 0.7.

FLOPs are counted analytically (2 per multiply-add): every forward
convolution, every adjoint convolution (the first layer's adjoint has 3
output channels), and the Gram matrix products; element-wise work is not
counted.

Run ``python -m server.descriptor._benchmark --help``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from server.descriptor._vgg import ARCHITECTURES, layer_sequence


def count_flops(arch, layers, n, height, width, *, gradient):
    """Analytic FLOPs of the Gram graph (``gradient=False``) or the loss+gradient graph."""
    widths = [w for block in ARCHITECTURES[arch] for w in block]
    deepest = max(k for k, (name, _, _) in enumerate(layer_sequence(arch)) if name in layers)
    flops, fan_in, h, w = 0, 3, height, width
    for k, (name, kind, index) in enumerate(layer_sequence(arch)[: deepest + 1]):
        if kind == "conv":
            conv = 2 * 9 * fan_in * widths[index] * h * w * n
            flops += conv * (2 if gradient else 1)
            fan_in = widths[index]
        elif kind == "pool":
            h, w = h // 2, w // 2
        if name in layers:
            gram = 2 * fan_in * fan_in * h * w * n
            flops += gram * (2 if gradient else 1)
    return flops


def _time(runs, repeats):
    """Minimum and median seconds of each callable, measured interleaved (so that load drift hits all alike)."""
    for run in runs:
        run()  # warm-up (allocations, NCHWc reorders)
    times = [[] for _ in runs]
    for _ in range(repeats):
        for run, spent in zip(runs, times):
            start = time.perf_counter()
            run()
            spent.append(time.perf_counter() - start)
    return [(min(spent), float(np.median(spent))) for spent in times]


def _plain_conv_session(channels, threads):
    import onnx
    import onnxruntime
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    kernel = numpy_helper.from_array((rng.standard_normal((channels, channels, 3, 3)) * 0.02).astype(np.float32), "W")
    bias = numpy_helper.from_array(np.zeros(channels, np.float32), "B")
    node = helper.make_node("Conv", ["x", "W", "B"], ["y"], kernel_shape=[3, 3], pads=[1, 1, 1, 1])
    graph = helper.make_graph([node], "conv", [helper.make_tensor_value_info("x", TensorProto.FLOAT,
                                                                             ["N", channels, "H", "W"])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, ["N", channels, "H", "W"])],
                              [kernel, bias])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 19)])
    onnx.checker.check_model(model)
    options = onnxruntime.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
    return onnxruntime.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])


def benchmark(*, tiles=15, size=192, padding="zero", repeats=3, threads=None, model_dir=None, rng=0):
    """Time the exported graphs on random tiles.

    Parameters
    ----------
    tiles, size : int
        Batch of ``tiles`` tiles of ``size x size`` pixels.
    padding : {'zero', 'circular'}
    repeats : int
        Timed rounds after one warm-up; each round runs the three graphs
        one after the other, and the minimum of each is reported.

    Returns
    -------
    report : dict
        Seconds (``forward_s``, ``loss_grad_s``, ``conv_s``), GFLOP counts
        and rates, ``ratio`` and ``efficiency`` (see the module docstring).
    """
    from server.descriptor._session import get_session, gram_layers, model_info

    rng = np.random.default_rng(rng)
    layers = gram_layers(model_dir=model_dir)
    manifest_arch = model_info(model_dir=model_dir)["models"][f"gram_{padding}"]["arch"]
    x = rng.random((tiles, 3, size, size), dtype=np.float32)
    gram = get_session(f"gram_{padding}", model_dir=model_dir, threads=threads, provider="cpu")
    loss_grad = get_session(f"gram_loss_grad_{padding}", model_dir=model_dir, threads=threads, provider="cpu")
    targets = dict(zip(layers, gram.run([f"gram_{n}" for n in layers], {"tiles": x[::-1].copy()})))
    feeds = {"tiles": x, "layer_weights": np.ones(len(layers), np.float32),
             **{f"target_{n}": targets[n] for n in layers}}
    conv = _plain_conv_session(256, threads)
    y = rng.random((tiles, 256, size // 4, size // 4), dtype=np.float32)
    (forward_s, forward_med), (loss_grad_s, loss_grad_med), (conv_s, _) = _time(
        [lambda: gram.run(None, {"tiles": x}), lambda: loss_grad.run(None, feeds),
         lambda: conv.run(None, {"x": y})], repeats)
    conv_flops = 2 * 9 * 256 * 256 * (size // 4) ** 2 * tiles
    fwd_flops = count_flops(manifest_arch, layers, tiles, size, size, gradient=False)
    lg_flops = count_flops(manifest_arch, layers, tiles, size, size, gradient=True)
    report = {
        "tiles": tiles, "size": size, "padding": padding, "threads": threads, "layers": layers,
        "forward_s": forward_s, "forward_median_s": forward_med,
        "loss_grad_s": loss_grad_s, "loss_grad_median_s": loss_grad_med,
        "conv_s": conv_s,
        "forward_gflop": fwd_flops / 1e9, "loss_grad_gflop": lg_flops / 1e9, "conv_gflop": conv_flops / 1e9,
        "forward_gflops": fwd_flops / forward_s / 1e9, "loss_grad_gflops": lg_flops / loss_grad_s / 1e9,
        "conv_gflops": conv_flops / conv_s / 1e9,
    }
    report["ratio"] = loss_grad_s / forward_s
    report["efficiency"] = report["loss_grad_gflops"] / report["conv_gflops"]
    return report


def main(argv=None):
    """Command line: print the benchmark report as JSON."""
    parser = argparse.ArgumentParser(prog="python -m server.descriptor._benchmark", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tiles", type=int, default=15)
    parser.add_argument("--size", type=int, default=192)
    parser.add_argument("--padding", choices=("zero", "circular"), default="zero")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    report = benchmark(tiles=args.tiles, size=args.size, padding=args.padding, repeats=args.repeats,
                       threads=args.threads)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
