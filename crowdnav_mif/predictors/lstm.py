"""The paper's learned baselines (§IV): displacement LSTM (``lstm``) and ILSTM (``ilstm``).

Both observe the last ``window`` = 20 positions (§IV) and roll out displacements
closed-loop. ILSTM also receives the vector to the goal at every step; as a stand-alone
predictor it forecasts toward each of the 34 region centres (uniform belief), and
:class:`ILSTMModel` is its :class:`~.ilm.MotionModel` form.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdnav_mif.predictors.base import (
    Prediction,
    Predictor,
    register_predictor,
    single_sample_prediction,
)
from crowdnav_mif.predictors.ilm import goal_conditioned_prediction
from crowdnav_mif.predictors.nets import DisplacementLSTM
from crowdnav_mif.predictors.weights import load_net, weights_path

#: observed window of the LSTM baselines [steps] (§IV)
WINDOW: int = 20


def _padded(observed: Sequence[np.ndarray], window: int) -> tuple[np.ndarray, np.ndarray]:
    """The last ``window`` points of each row, zero-padded (B, T, 2) float32, and lengths (B,)."""
    hists = [np.asarray(h, np.float64).reshape(-1, 2)[-window:] for h in observed]
    lens = np.array([len(h) for h in hists], np.int64)
    if lens.min(initial=1) < 1:
        raise ValueError("every observed history needs at least one point")
    pad = np.zeros((len(hists), int(lens.max()), 2), np.float32)
    for i, h in enumerate(hists):
        pad[i, : len(h)] = h
    return pad, lens


def _rollout(
    net: DisplacementLSTM,
    observed: Sequence[np.ndarray],
    steps: int,
    goals: np.ndarray | None,
    window: int,
    device: str,
) -> np.ndarray:
    """Closed-loop forecast (B, steps, 2) [m] from the last ``window`` points of each row."""
    pad, lens = _padded(observed, window)
    # work relative to the last point in float64 out, float32 inside the net
    with torch.inference_mode():
        g = None if goals is None else torch.from_numpy(goals.astype(np.float32)).to(device)
        y = net(torch.from_numpy(pad).to(device), torch.from_numpy(lens).to(device), steps, g)
    return y.double().cpu().numpy()


class FastRollout:
    """The goal-free :class:`DisplacementLSTM` rollout as fused tensor ops (inference only).

    The same function as ``net(history, lengths, steps)`` up to float32 rounding (tested),
    without ``nn.LSTM``'s per-call overhead at each closed-loop step: the fed-back input
    ``d / step_scale = W_o h + b_o`` is folded into the embedding (``e = relu(W_e W_o h +
    W_e b_o + b_e)``), so a step is one small matrix product and one fused ``lstm_cell``; the
    displacements of all steps are projected in one product at the end. The observed
    window runs unpacked, one call per distinct length (usually one: the full window).
    """

    def __init__(self, net: DisplacementLSTM) -> None:
        if net.goal_input:
            raise ValueError("FastRollout is for the goal-free LSTM")
        self.net = net
        lin, lstm, out = net.embed[0], net.lstm, net.out
        with torch.no_grad():
            w_o, b_o = out.weight.detach(), out.bias.detach()
            self.w_eo = (lin.weight.detach() @ w_o).T.contiguous()  # (H, E)
            self.b_eo = lin.weight.detach() @ b_o + lin.bias.detach()  # (E,)
            self.cell = tuple(getattr(lstm, f"{k}_l0").detach() for k in
                              ("weight_ih", "weight_hh", "bias_ih", "bias_hh"))
            self.w_o, self.b_o = w_o.T.contiguous() * net.step_scale, b_o * net.step_scale

    def __call__(self, history: torch.Tensor, lengths: torch.Tensor, steps: int) -> torch.Tensor:
        """Future positions (B, steps, 2) [m]; arguments as :meth:`DisplacementLSTM.forward`."""
        net, b = self.net, history.shape[0]
        disp = torch.diff(history, dim=1, prepend=history[:, :1])
        n_in = torch.clamp(lengths - 1, min=1)
        idx = torch.arange(history.shape[1], device=history.device)
        start = (lengths > 1).long()
        gather = torch.clamp(idx[None, :] + start[:, None], max=history.shape[1] - 1)
        disp = torch.gather(disp, 1, gather[..., None].expand(-1, -1, 2))
        x = net._inputs(disp, disp, None)
        n_list = n_in.tolist()
        weights = net.lstm._flat_weights
        if min(n_list) == max(n_list):  # the usual case: every row has the full window
            n = n_list[0]
            zero = x.new_zeros((1, b, net.hidden))
            _, h_n, c_n = torch.lstm(x[:, :n].contiguous(), (zero, zero), weights, True, 1,
                                     0.0, False, False, True)
            h, c = h_n[0], c_n[0]
        else:
            h = x.new_empty((b, net.hidden))
            c = torch.empty_like(h)
            for n in sorted(set(n_list)):
                rows = torch.nonzero(n_in == n).reshape(-1)
                _, (h_n, c_n) = net.lstm(x[rows, :n])
                h[rows], c[rows] = h_n[0], c_n[0]
        if int(steps) < 1:
            return history.new_zeros((b, 0, 2))
        hs = _closed_loop(h, c, int(steps), self.b_eo, self.w_eo, *self.cell)
        d = hs @ self.w_o + self.b_o  # (B, steps, 2) [m]
        rows = torch.arange(b, device=history.device)
        return history[rows, lengths - 1][:, None] + torch.cumsum(d, dim=1)


def _closed_loop(h: torch.Tensor, c: torch.Tensor, steps: int, b_eo: torch.Tensor,
                 w_eo: torch.Tensor, w_ih: torch.Tensor, w_hh: torch.Tensor,
                 b_ih: torch.Tensor, b_hh: torch.Tensor) -> torch.Tensor:
    """Hidden states (B, steps, H) of the closed loop from the window's final (h, c).

    (``torch.jit.script`` of this loop was measured: no faster at one row, and its addmm
    rounds differently in the last bit, so it is plain Python.)
    """
    hs = [h]
    for _ in range(steps - 1):
        e = torch.relu(torch.addmm(b_eo, h, w_eo))
        h, c = torch.lstm_cell(e, (h, c), w_ih, w_hh, b_ih, b_hh)
        hs.append(h)
    return torch.stack(hs, dim=1)


def _fast_rollout(
    fast: FastRollout, observed: Sequence[np.ndarray], steps: int, window: int, device: str
) -> np.ndarray:
    """:func:`_rollout` through :class:`FastRollout` (goal-free LSTM)."""
    pad, lens = _padded(observed, window)
    with torch.inference_mode():
        y = fast(torch.from_numpy(pad).to(device), torch.from_numpy(lens).to(device), steps)
    return y.double().cpu().numpy()


def _load(kind: str, weights: str | None, device: str) -> tuple[DisplacementLSTM, str]:
    net, meta = load_net(weights_path(weights or kind), kind, None, device)
    return net, meta["sha256"]


class ILSTMModel:
    """ILSTM as a :class:`~.ilm.MotionModel`: rolls out ``max_steps`` toward each goal.

    ILSTM does not take ``T_g``; rows are held at their position at step ``t_go`` after it,
    as the protocol asks.
    """

    name = "ilstm"

    def __init__(self, net: DisplacementLSTM, digest: str = "unknown", device: str = "cpu",
                 window: int = WINDOW) -> None:
        if not net.goal_input:
            raise ValueError("ILSTMModel needs a goal-input DisplacementLSTM")
        self.net, self.digest, self.device, self.window = net.eval(), digest, device, window

    @classmethod
    def pretrained(cls, weights: str | Path | None = None, device: str = "cpu") -> ILSTMModel:
        """The shipped ``ilstm.pt`` (or ``weights``, a file path)."""
        net, digest = _load("ilstm", str(weights) if weights else None, device)
        return cls(net, digest, device)

    @classmethod
    def untrained(cls, seed: int = 0, device: str = "cpu") -> ILSTMModel:
        """Random weights (seeded), for tests."""
        torch.manual_seed(seed)
        return cls(DisplacementLSTM(goal_input=True).to(device), f"untrained-seed{seed}", device)

    def cache_key(self) -> dict[str, Any]:
        """Name, window and weight digest."""
        return {"name": self.name, "window": self.window, "weights": self.digest}

    def predict_future(
        self,
        observed: Sequence[np.ndarray],
        goals: np.ndarray,
        t_go: np.ndarray,
        max_steps: int | None = None,
    ) -> np.ndarray:
        """See :meth:`~.ilm.MotionModel.predict_future`."""
        b = len(observed)
        goals = np.asarray(goals, np.float64).reshape(b, 2)
        t_go = np.maximum(np.asarray(t_go, np.int64).reshape(b), 1)
        length = int(max_steps) if max_steps is not None else int(t_go.max(initial=1))
        if b == 0:
            return np.zeros((0, length, 2))
        fut = _rollout(self.net, observed, length, goals, self.window, self.device)
        hold = np.minimum(np.arange(length)[None, :], t_go[:, None] - 1)
        return np.take_along_axis(fut, hold[..., None], axis=1)


class _LearnedPredictor(Predictor):
    """Shared config: ``weights`` (a ``.pt`` file; None = shipped), ``device``, ``window``."""

    kind = ""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Defaults."""
        return {**super().default_config(), "weights": None, "device": "cpu",
                "window": WINDOW}  # [steps] observed window

    def __init__(self, **config: Any) -> None:
        super().__init__(**config)
        self.net, self.digest = _load(self.kind, self.config["weights"], self.config["device"])

    def cache_key(self) -> dict[str, Any]:
        """Name, config and weight digest."""
        return {**super().cache_key(), "weights_sha256": self.digest}


@register_predictor("lstm")
class LSTMPredictor(_LearnedPredictor):
    """Displacement LSTM on the last 20 observed steps, one deterministic sample."""

    name = "lstm"
    kind = "lstm"

    def __init__(self, **config: Any) -> None:
        super().__init__(**config)
        self._fast = FastRollout(self.net)

    def _predict(self, ids: np.ndarray, histories: list[np.ndarray], horizon: int) -> Prediction:
        fut = _fast_rollout(self._fast, histories, horizon, int(self.config["window"]),
                            self.config["device"])
        return single_sample_prediction(ids, fut)


@register_predictor("ilstm")
class ILSTMPredictor(_LearnedPredictor):
    """ILSTM toward each of the 34 region centres; uniform belief (no filter)."""

    name = "ilstm"
    kind = "ilstm"
    uses_intentions = True

    def __init__(self, **config: Any) -> None:
        super().__init__(**config)
        self.model = ILSTMModel(self.net, self.digest, self.config["device"],
                                int(self.config["window"]))

    @property
    def n_samples(self) -> int:
        """One sample per intention."""
        return 34

    def _predict(self, ids: np.ndarray, histories: list[np.ndarray], horizon: int) -> Prediction:
        return goal_conditioned_prediction(ids, histories, horizon, self.model, self.dt)
