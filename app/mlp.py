"""The MLP surrogate's network and its training (paper §III-C), in torch only.

:class:`app.surrogates.TorchMLPRegressor` wraps these as a scikit-learn estimator. They are
apart so that a child process (:func:`fit_net_in_child`, how two arms train side by side)
imports torch and nothing else: it starts and fits a tiny net in 0.9 s here, where a
multiprocessing child of a script importing app.optimize took 3.5 s.

Training is mini-batch Adam (torch's defaults: betas 0.9, 0.999, eps 1e-8) on the MSE, with a
linear warm-up over 5 % of the steps and then cosine decay to zero, deterministic for a seed.
Its backward pass and Adam update are written out on one flat parameter vector: at these
sizes autograd and torch.optim cost as much as the matrix products (0.93 ms a step against
0.51 ms here), and the steps are the same (tests/test_optimize.py checks them against
autograd and torch.optim.Adam).
"""

from __future__ import annotations

import os
import pickle
import queue
import subprocess
import sys
import threading

import numpy as np
import torch

from app.errors import Cancelled


def relu_net(n_in: int, hidden: tuple[int, ...], n_out: int) -> torch.nn.Sequential:
    """Linear layers of the ``hidden`` widths with ReLUs between them, float32."""
    layers, width = [], n_in
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    layers.append(torch.nn.Linear(width, n_out))
    return torch.nn.Sequential(*layers).float()


def fit_net(X, Z, hidden, lr, epochs, batch, seed, n_threads=1, progress=None, cancel=None) -> torch.nn.Sequential:
    """A :func:`relu_net` fitted to X (M, n_in) → Z (M, n_out), both float arrays.

    n_threads: torch's intra-op threads, set process-wide. progress(fraction) is called every
    10 epochs; cancel() returning True raises :class:`Cancelled` between epochs.
    """
    torch.set_num_threads(n_threads)
    torch.manual_seed(seed)
    net = relu_net(X.shape[1], hidden, Z.shape[1])
    Xt = torch.from_numpy(np.array(X, dtype=np.float32))  # a copy: the caller's array may be read-only
    Zt = torch.from_numpy(np.array(Z, dtype=np.float32))
    # Adam's moments of the near-zero gradients of inactive units go subnormal, and
    # arithmetic on subnormals is ~15x slower here: flush them (this thread only; the
    # training took 10.6 s with them and 8.1 s without, same RMSE).
    torch.set_flush_denormal(True)
    try:
        with torch.no_grad():
            _train(net, Xt, Zt, lr, epochs, batch, seed, progress, cancel)
    finally:
        torch.set_flush_denormal(False)
    return net.eval()


def _train(net, Xt, Zt, lr, epochs, batch, seed, progress, cancel) -> None:
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    params = [p for m in linears for p in (m.weight, m.bias)]
    flat = torch.cat([p.reshape(-1) for p in params])
    grad, m1, m2 = torch.zeros_like(flat), torch.zeros_like(flat), torch.zeros_like(flat)
    grads, start = [], 0
    for p in params:  # the parameters and their gradients become views of the flat vectors
        p.data = flat[start : start + p.numel()].view_as(p)
        grads.append(grad[start : start + p.numel()].view_as(p))
        start += p.numel()
    n = len(Xt)
    total = epochs * max(1, int(np.ceil(n / batch)))
    warm = max(1, total // 20)
    k = np.arange(total)
    lrs = lr * np.minimum(1.0, (k + 1) / warm) * 0.5 * (1.0 + np.cos(np.pi * k / total))
    beta1, beta2, eps = 0.9, 0.999, 1e-8
    gen = torch.Generator().manual_seed(seed)
    acts = [None] * (len(linears) + 1)
    step = 0
    for epoch in range(epochs):
        if cancel is not None and cancel():
            raise Cancelled("training cancelled")
        perm = torch.randperm(n, generator=gen)
        Xp, Zp = Xt[perm], Zt[perm]  # one gather an epoch; the batches are views
        for start in range(0, n, batch):
            h = acts[0] = Xp[start : start + batch]
            for i, lin in enumerate(linears):
                h = torch.addmm(lin.bias, h, lin.weight.t())
                if i < len(linears) - 1:
                    h.relu_()
                acts[i + 1] = h
            g = (h - Zp[start : start + batch]).mul_(2.0 / h.numel())  # d(MSE)/d(output)
            for i in range(len(linears) - 1, -1, -1):
                torch.mm(g.t(), acts[i], out=grads[2 * i])
                torch.sum(g, 0, out=grads[2 * i + 1])
                if i > 0:  # through the layer, then through the ReLU that made its input
                    g = torch.ops.aten.threshold_backward(torch.mm(g, linears[i].weight), acts[i], 0.0)
            step += 1
            m1.lerp_(grad, 1.0 - beta1)
            m2.mul_(beta2).addcmul_(grad, grad, value=1.0 - beta2)
            denom = m2.sqrt().div_(np.sqrt(1.0 - beta2**step)).add_(eps)
            flat.addcdiv_(m1, denom, value=-lrs[step - 1] / (1.0 - beta1**step))
        if progress is not None and (epoch % 10 == 9 or epoch == epochs - 1):
            progress((epoch + 1) / epochs)


def fit_net_in_child(X, Z, progress=None, cancel=None, **params) -> torch.nn.Sequential:
    """:func:`fit_net` in a child Python process; progress and cancel work as there (cancel
    is polled every 0.1 s and kills the child).

    Not multiprocessing: its spawn re-imports the caller's main module in the child (the
    whole dashboard or CLI, 2.2 s more to start here) and fails in a script without an
    ``if __name__ == "__main__"`` guard; fork is unsafe beside running threads. The child
    runs :func:`_serve`, which imports torch only.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}  # finds app as the caller does
    child = subprocess.Popen([sys.executable, "-c", "from app.mlp import _serve; _serve()"],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
    messages: queue.Queue = queue.Queue()

    def read():
        try:
            while True:
                messages.put(pickle.load(child.stdout))
        except (EOFError, pickle.UnpicklingError, OSError):
            messages.put(("ended", None))

    reader = threading.Thread(target=read, daemon=True, name="baseplace-mlp-reader")
    reader.start()
    try:
        pickle.dump((params, np.asarray(X), np.asarray(Z)), child.stdin)
        child.stdin.close()
    except BrokenPipeError:
        pass  # the child died at start; the reader reports it
    try:
        while True:
            try:
                kind, value = messages.get(timeout=0.1)
            except queue.Empty:
                if cancel is not None and cancel():
                    raise Cancelled("training cancelled") from None
                continue
            if kind == "progress":
                if progress is not None:
                    progress(value)
            elif kind == "error":
                raise RuntimeError(f"MLP training failed: {value}")
            elif kind == "ended":
                raise RuntimeError(f"MLP training process ended without a result (exit code {child.wait()})")
            else:
                net = relu_net(X.shape[1], params["hidden"], Z.shape[1])
                net.load_state_dict({k: torch.as_tensor(v) for k, v in value.items()})
                return net.eval()
    finally:
        child.kill()
        child.wait()
        reader.join(timeout=5)  # the dead child's pipe gives it EOF; close the pipe only after it stops reading
        child.stdout.close()


def _serve() -> None:
    """The child's side of fit_net_in_child: (params, X, Z) pickled on stdin; progress, then
    the fitted state or why not, pickled on stdout."""
    out = sys.stdout.buffer
    sys.stdout = sys.stderr  # a stray print must not corrupt the pickled stream

    def send(kind, value):
        pickle.dump((kind, value), out)
        out.flush()

    try:
        params, X, Z = pickle.load(sys.stdin.buffer)
        net = fit_net(X, Z, progress=lambda f: send("progress", f), **params)
        send("done", {k: v.detach().numpy() for k, v in net.state_dict().items()})
    except BaseException as exc:  # reported to the parent, which raises it
        send("error", f"{type(exc).__name__}: {exc}")
