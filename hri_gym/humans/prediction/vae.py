"""The thesis's two VAEs (thesis 4.2, after Bütepage et al., ICRA 2018), in PyTorch.

Each model maps a window of past frames to a window of future frames through an encoder, a
latent Gaussian, a *transitioner* (the prediction in latent space), a second latent Gaussian and
a decoder:

* limbs (torso static), continuous: 50 x 8 x 3 = 1200 -> [1500, 500] -> latent 50 -> [100] ->
  latent 50 -> [500, 1500] -> 1200 means + 1200 log-sigmas, trained with the Gaussian negative
  log-likelihood (thesis eq. 4.8) plus the KL divergence of both latents from N(0, I);
  ``continuous=False`` gives the discrete variant (mean only, squared error);
* torso, discrete: 150 -> [200, 100] -> latent 20 -> [40] -> latent 20 -> [100, 200] -> 150.

The decoder's mean is the change from the last history frame (the predictor adds the last frame
back), which makes "nothing moves" the easy answer the untrained model starts from. At
prediction time the latents are their means (no sampling). :func:`vae_loss` is the negative
ELBO; with ``mean_loss="point"`` (what the shipped weights were trained with) the mean learns
from the Euclidean point error and the sigma from eq. 4.8 around the gradient-stopped mean.

Importing this module needs ``torch`` (the ``predict`` extra).
"""

from __future__ import annotations

import io
import itertools
import math
import os
from dataclasses import asdict, dataclass, fields
from typing import IO, Any, NamedTuple

import torch
from torch import nn

from hri_gym.validation import positive

__all__ = [
    "WEIGHTS_FORMAT",
    "PoseVAE",
    "VAEConfig",
    "VAELoss",
    "VAEOutput",
    "WeightsError",
    "load_weights",
    "run_layers",
    "save_weights",
    "vae_loss",
]

#: Tag stored in every weights file.
WEIGHTS_FORMAT = "hri_gym.vae/1"


class WeightsError(ValueError):
    """A weights file is unreadable, of another format, or doesn't match the model's shapes."""


@dataclass(frozen=True)
class VAEConfig:
    """Sizes and options of one VAE (the defaults are the thesis's limb model).

    Attributes:
        frames_in: history frames (50).
        frames_out: forecast frames (50).
        points: points per frame (8 for the limbs, 1 for the torso).
        encoder: hidden layer sizes of the encoder.
        latent: size of both latent Gaussians.
        transitioner: hidden layer sizes of the transitioner.
        decoder: hidden layer sizes of the decoder.
        continuous: output a per-coordinate sigma too (Gaussian NLL) or the mean only (MSE).
        dropout: dropout rate after each hidden layer while training (0 for none).
        scale: data units per model unit (inputs are divided by it, outputs multiplied):
            1 for the normalised limbs, 0.1 m for the torso.
        log_sigma_min, log_sigma_max: clamp of the predicted log-sigma (model units).
    """

    frames_in: int = 50
    frames_out: int = 50
    points: int = 8
    encoder: tuple[int, ...] = (1500, 500)
    latent: int = 50
    transitioner: tuple[int, ...] = (100,)
    decoder: tuple[int, ...] = (500, 1500)
    continuous: bool = True
    dropout: float = 0.0
    scale: float = 1.0
    log_sigma_min: float = -7.0
    log_sigma_max: float = 2.0

    def __post_init__(self) -> None:
        for name in ("frames_in", "frames_out", "points", "latent"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"VAEConfig.{name} must be an integer >= 1; got {v!r}")
        for name in ("encoder", "transitioner", "decoder"):
            sizes = tuple(getattr(self, name))
            if not sizes or any(int(s) != s or s < 1 for s in sizes):
                raise ValueError(f"VAEConfig.{name} must be a non-empty list of sizes >= 1; got {sizes!r}")
            object.__setattr__(self, name, tuple(int(s) for s in sizes))
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"VAEConfig.dropout must be in [0, 1); got {self.dropout!r}")
        positive(self.scale, "VAEConfig.scale")

    @classmethod
    def limbs(cls, **changes: Any) -> VAEConfig:
        """The thesis's limb model (torso static), continuous."""
        return cls(**changes)

    @classmethod
    def torso(cls, **changes: Any) -> VAEConfig:
        """The thesis's torso model, discrete, in units of 0.1 m."""
        base: dict[str, Any] = dict(
            points=1,
            encoder=(200, 100),
            latent=20,
            transitioner=(40,),
            decoder=(100, 200),
            continuous=False,
            scale=0.1,
        )
        base.update(changes)
        return cls(**base)

    @property
    def in_dim(self) -> int:
        return self.frames_in * self.points * 3

    @property
    def out_dim(self) -> int:
        return self.frames_out * self.points * 3

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("encoder", "transitioner", "decoder"):
            d[name] = list(d[name])
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VAEConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise WeightsError(f"unknown VAE config field(s) {sorted(unknown)}")
        kwargs = dict(data)
        for name in ("encoder", "transitioner", "decoder"):
            if name in kwargs:
                kwargs[name] = tuple(kwargs[name])
        return cls(**kwargs)


class VAEOutput(NamedTuple):
    """A forward pass, in model units."""

    #: ``(B, frames_out * points * 3)`` predicted change from the last history frame.
    mean: torch.Tensor
    #: ``(B, out_dim)`` log-sigma of each coordinate, or None for a discrete model.
    log_sigma: torch.Tensor | None
    #: ``(B,)`` KL divergence of both latent Gaussians from N(0, I), summed over their sizes.
    kl: torch.Tensor


def _mlp(sizes: list[int], dropout: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers.append(nn.Linear(a, b))
        layers.append(nn.ReLU())
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


def _kl(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    return 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).sum(dim=-1)


class PoseVAE(nn.Module):
    """Encoder -> latent -> transitioner -> latent -> decoder (thesis Fig. 4.4).

    ``forward(x)`` takes ``(B, frames_in * points * 3)`` history in data units (flattened frame by
    frame) and returns a :class:`VAEOutput` in *model* units (divide data by ``config.scale``).
    Use :meth:`predict` for data units.
    """

    def __init__(self, config: VAEConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or VAEConfig()
        self.encoder = _mlp([cfg.in_dim, *cfg.encoder], cfg.dropout)
        self.enc_mu = nn.Linear(cfg.encoder[-1], cfg.latent)
        self.enc_logvar = nn.Linear(cfg.encoder[-1], cfg.latent)
        self.transitioner = _mlp([cfg.latent, *cfg.transitioner], cfg.dropout)
        self.trans_mu = nn.Linear(cfg.transitioner[-1], cfg.latent)
        self.trans_logvar = nn.Linear(cfg.transitioner[-1], cfg.latent)
        self.decoder = _mlp([cfg.latent, *cfg.decoder], cfg.dropout)
        self.dec_mean = nn.Linear(cfg.decoder[-1], cfg.out_dim)
        self.dec_log_sigma = nn.Linear(cfg.decoder[-1], cfg.out_dim) if cfg.continuous else None
        # Start near "no change" with a moderate sigma.
        nn.init.zeros_(self.dec_mean.bias)
        with torch.no_grad():
            self.dec_mean.weight.mul_(0.1)
        if self.dec_log_sigma is not None:
            nn.init.constant_(self.dec_log_sigma.bias, -2.0)
            with torch.no_grad():
                self.dec_log_sigma.weight.mul_(0.1)
        # Latent log-variances start small so that the first samples are informative.
        nn.init.constant_(self.enc_logvar.bias, -4.0)
        nn.init.constant_(self.trans_logvar.bias, -4.0)

    def forward(self, x: torch.Tensor, sample: bool | None = None) -> VAEOutput:
        """``x`` ``(B, in_dim)`` in data units. ``sample`` (default: ``self.training``) draws the
        latents with the reparameterisation trick (thesis eq. 4.4); otherwise their means."""
        cfg = self.config
        if x.ndim != 2 or x.shape[1] != cfg.in_dim:
            raise ValueError(f"PoseVAE input must have shape (B, {cfg.in_dim}); got {tuple(x.shape)}")
        draw = self.training if sample is None else sample
        h = self.encoder(x / cfg.scale)
        mu1, lv1 = self.enc_mu(h), self.enc_logvar(h).clamp(-12.0, 6.0)
        z = mu1 + torch.randn_like(mu1) * (0.5 * lv1).exp() if draw else mu1
        h = self.transitioner(z)
        mu2, lv2 = self.trans_mu(h), self.trans_logvar(h).clamp(-12.0, 6.0)
        z = mu2 + torch.randn_like(mu2) * (0.5 * lv2).exp() if draw else mu2
        h = self.decoder(z)
        mean = self.dec_mean(h)
        log_sigma = None
        if self.dec_log_sigma is not None:
            log_sigma = self.dec_log_sigma(h).clamp(cfg.log_sigma_min, cfg.log_sigma_max)
        return VAEOutput(mean, log_sigma, _kl(mu1, lv1) + _kl(mu2, lv2))

    @torch.no_grad()
    def predict(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Deterministic forecast in data units: ``(change from the last frame, sigma or None)``,
        each ``(B, out_dim)``. Runs the mean path only (no latent variances)."""
        cfg = self.config
        h = self.encoder(x / cfg.scale)
        h = self.transitioner(self.enc_mu(h))
        h = self.decoder(self.trans_mu(h))
        mean = self.dec_mean(h) * cfg.scale
        if self.dec_log_sigma is None:
            return mean, None
        log_sigma = self.dec_log_sigma(h).clamp(cfg.log_sigma_min, cfg.log_sigma_max)
        return mean, log_sigma.exp() * cfg.scale


    def inference_layers(self) -> list[tuple[torch.Tensor, torch.Tensor, bool]]:
        """The mean path of :meth:`predict` as ``(weight^T, bias, relu)`` layers in model units,
        the decoder's two heads fused into one (``[mean, log_sigma]``): a faster form for one
        window at a time (see :func:`run_layers`). Copies of the current weights."""

        def linear(m: nn.Linear, relu: bool) -> tuple[torch.Tensor, torch.Tensor, bool]:
            return m.weight.detach().T.contiguous(), m.bias.detach().clone(), relu

        def mlp(seq: nn.Sequential) -> list[tuple[torch.Tensor, torch.Tensor, bool]]:
            return [linear(m, True) for m in seq if isinstance(m, nn.Linear)]

        layers = [*mlp(self.encoder), linear(self.enc_mu, False), *mlp(self.transitioner),
                  linear(self.trans_mu, False), *mlp(self.decoder)]
        if self.dec_log_sigma is None:
            layers.append(linear(self.dec_mean, False))
        else:
            w = torch.cat([self.dec_mean.weight, self.dec_log_sigma.weight]).detach().T.contiguous()
            b = torch.cat([self.dec_mean.bias, self.dec_log_sigma.bias]).detach().clone()
            layers.append((w, b, False))
        return layers


def run_layers(layers: list[tuple[torch.Tensor, torch.Tensor, bool]], x: torch.Tensor) -> torch.Tensor:
    """Apply :meth:`PoseVAE.inference_layers` to ``x`` ``(B, in_dim)`` in model units."""
    h = x
    for w, b, relu in layers:
        h = torch.addmm(b, h, w)
        if relu:
            h = torch.relu_(h)
    return h


class VAELoss(NamedTuple):
    """One batch's loss and its parts (means over the batch)."""

    total: torch.Tensor
    #: Reconstruction term per sample: Gaussian NLL (continuous) or 0.5 x squared error
    #: (discrete), summed over the observed coordinates, model units.
    reconstruction: torch.Tensor
    kl: torch.Tensor
    #: Mean squared error per observed coordinate, model units (for monitoring).
    mse: torch.Tensor


_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def vae_loss(
    out: VAEOutput,
    target: torch.Tensor,
    mask: torch.Tensor | None = None,
    *,
    kl_weight: float = 1.0,
    scale: float = 1.0,
    nll_beta: float = 0.0,
    mean_loss: str = "likelihood",
    point_scale: float = 0.05,
) -> VAELoss:
    """The negative ELBO of one batch (thesis eq. 4.7 with the reconstruction term of eq. 4.8).

    Args:
        out: the model's forward pass.
        target: ``(B, out_dim)`` true change from the last history frame, data units.
        mask: ``(B, out_dim)`` 1 where the coordinate was observed (None: all).
        kl_weight: weight of the KL term (1 is the ELBO).
        scale: the model's ``config.scale`` (target is divided by it).
        nll_beta: the beta-NLL weighting (Seitzer et al., ICLR 2022): each coordinate's NLL
            is multiplied by its (gradient-stopped) ``sigma ** (2 * nll_beta)``. 0 is eq. 4.8;
            larger values stop the NLL from trading the mean's accuracy for small sigmas
            (1 gives the mean the gradient of the squared error).
        mean_loss: ``"likelihood"``: the mean is trained by the reconstruction term itself
            (eq. 4.8 for a continuous model, 0.5 x squared error for a discrete one);
            ``"point"``: the mean is trained on the Euclidean error of each 3-D point divided
            by ``point_scale`` (model units; the negative log-likelihood of an isotropic
            Laplace-like density, up to a constant: the mean per-joint error the predictor is
            judged on), and a continuous model's sigma by eq. 4.8 around the gradient-stopped
            mean.
        point_scale: the error scale of ``mean_loss="point"``, model units.
    """
    if mean_loss not in ("likelihood", "point"):
        raise ValueError(f"mean_loss must be 'likelihood' or 'point'; got {mean_loss!r}")
    y = target / scale
    err = y - out.mean
    m = torch.ones_like(err) if mask is None else mask.to(err.dtype)
    e_fit = err.detach() if mean_loss == "point" else err
    if out.log_sigma is None:
        rec = 0.5 * e_fit.pow(2) if mean_loss == "likelihood" else torch.zeros_like(err)
    else:
        rec = _HALF_LOG_2PI + out.log_sigma + 0.5 * e_fit.pow(2) * torch.exp(-2.0 * out.log_sigma)
        if nll_beta:
            rec = rec * torch.exp(2.0 * nll_beta * out.log_sigma.detach())
    rec_sum = (rec * m).sum(dim=-1)
    if mean_loss == "point":
        b = err.shape[0]
        dist = torch.sqrt(err.reshape(b, -1, 3).pow(2).sum(-1) + 1e-12)
        rec_sum = rec_sum + (dist * m.reshape(b, -1, 3)[..., 0]).sum(-1) / point_scale
    kl = out.kl
    total = (rec_sum + kl_weight * kl).mean()
    mse = (err.pow(2) * m).sum() / m.sum().clamp_min(1.0)
    return VAELoss(total, rec_sum.mean(), kl.mean(), mse)


# --------------------------------------------------------------------------------------------
# Weights files
# --------------------------------------------------------------------------------------------


def save_weights(
    model: PoseVAE,
    path: str | os.PathLike[str] | IO[bytes],
    *,
    dtype: torch.dtype = torch.float16,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write ``model``'s config and weights (stored as ``dtype``) to ``path``."""
    state = {k: v.detach().to("cpu", dtype) for k, v in model.state_dict().items()}
    torch.save(
        {"format": WEIGHTS_FORMAT, "config": model.config.to_dict(), "state_dict": state,
         "extra": dict(extra or {})},
        path,
    )


def load_weights(
    source: str | os.PathLike[str] | IO[bytes] | bytes,
    *,
    expect: VAEConfig | None = None,
    name: str = "weights",
) -> tuple[PoseVAE, dict[str, Any]]:
    """Load a model written by :func:`save_weights`, in float32 and eval mode.

    Args:
        source: a path, an open binary file or the file's bytes.
        expect: when given, the stored config's shapes must match it (frames, points, layer
            sizes, latent size, continuous or not).
        name: what to call the file in error messages.

    Returns:
        ``(model, extra)``.

    Raises:
        WeightsError: on an unreadable file, another format, a config other than ``expect``, or
            a tensor whose shape doesn't match the model built from the stored config.
    """
    try:
        if isinstance(source, bytes):
            source = io.BytesIO(source)
        blob = torch.load(source, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise WeightsError(f"{name}: cannot read the VAE weights file: {exc}") from exc
    if not isinstance(blob, dict) or blob.get("format") != WEIGHTS_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise WeightsError(f"{name}: not a hri_gym VAE weights file (format {got!r}, expected {WEIGHTS_FORMAT!r})")
    try:
        config = VAEConfig.from_dict(dict(blob["config"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise WeightsError(f"{name}: bad model config in the weights file: {exc}") from exc
    if expect is not None:
        keys = ("frames_in", "frames_out", "points", "encoder", "latent", "transitioner",
                "decoder", "continuous")
        diff = [f"{k}: file {getattr(config, k)!r}, expected {getattr(expect, k)!r}"
                for k in keys if getattr(config, k) != getattr(expect, k)]
        if diff:
            raise WeightsError(f"{name}: the weights are for another model shape ({'; '.join(diff)})")
    model = PoseVAE(config)
    state = blob.get("state_dict")
    if not isinstance(state, dict):
        raise WeightsError(f"{name}: the weights file has no state_dict")
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = [f"{k} {tuple(state[k].shape)} != {tuple(v.shape)}"
             for k, v in own.items() if k in state and tuple(state[k].shape) != tuple(v.shape)]
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing tensors {missing}")
        if unexpected:
            parts.append(f"unexpected tensors {unexpected}")
        if wrong:
            parts.append(f"shape mismatch {wrong}")
        raise WeightsError(f"{name}: the weights don't match the model's shapes: {'; '.join(parts)}")
    bad = [k for k, v in state.items() if not torch.isfinite(v.float()).all()]
    if bad:
        raise WeightsError(f"{name}: non-finite weights in {bad}")
    model.load_state_dict({k: v.float() for k, v in state.items()})
    model.eval()
    extra = blob.get("extra")
    return model, dict(extra) if isinstance(extra, dict) else {}
