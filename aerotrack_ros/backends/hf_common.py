"""Shared loading helpers for the transformers backends: device, dtype, checkpoint checks.

Everything here imports torch/transformers lazily so that importing the package core stays light.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from aerotrack_ros.core.types import check_image  # noqa: F401 - the back-ends' image check is core's

logger = logging.getLogger(__name__)


def resolve_device(device: str, param: str = "device") -> Any:
    """Return a ``torch.device`` for ``'cpu'``, ``'cuda'`` or ``'cuda:N'``, or raise ``ValueError``."""
    import torch

    text = str(device).strip().lower()
    if text == "cpu":
        return torch.device("cpu")
    if text == "cuda" or text.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(f"{param}={device!r} but CUDA is not available on this machine (use 'cpu')")
        index = 0
        if text.startswith("cuda:"):
            try:
                index = int(text.split(":", 1)[1])
            except ValueError:
                raise ValueError(f"{param}={device!r} is not 'cuda:N' with an integer N") from None
        count = torch.cuda.device_count()
        if not 0 <= index < count:
            raise ValueError(f"{param}={device!r} but only {count} CUDA device(s) exist (cuda:0..cuda:{count - 1})")
        return torch.device("cuda", index)
    raise ValueError(f"{param}={device!r} is not one of 'cpu', 'cuda', 'cuda:N'")


def resolve_dtype(device: Any, half: bool) -> Any:
    """fp16 only on CUDA; on CPU ``half`` is ignored with a warning (fp16 CPU kernels are slow or missing)."""
    import torch

    if half and device.type == "cuda":
        return torch.float16
    if half:
        logger.warning("half=True ignored on %s: fp16 is used on CUDA only", device)
    return torch.float32


def _download_hint(model: str, default_hub_id: str, param: str) -> str:
    hub_id = model if not _looks_like_path(model) else default_hub_id
    return (f"download {hub_id} on a connected machine with `huggingface-cli download {hub_id} "
            f"--local-dir <dir>` (safetensors weights), copy <dir> here and set {param} to that directory")


def _looks_like_path(model: str) -> bool:
    return model.startswith(("/", ".", "~")) or model.count("/") != 1 or Path(model).expanduser().exists()


def load_config(model: str, expected_types: tuple[str, ...], default_hub_id: str, param: str,
                local_files_only: bool = False) -> Any:
    """Load and check the checkpoint's config: exists, reachable, and of one of ``expected_types``."""
    from transformers import AutoConfig

    if not model or not str(model).strip():
        raise ValueError(f"{param} is empty; {_download_hint(default_hub_id, default_hub_id, param)}")
    model = str(model)
    if _looks_like_path(model):
        path = Path(model).expanduser()
        if not path.is_dir():
            raise ValueError(f"{param}={model!r}: no such model directory; {_download_hint(model, default_hub_id, param)}")
        if not (path / "config.json").is_file():
            raise ValueError(f"{param}={model!r} has no config.json (expected a save_pretrained / hub snapshot "
                             f"directory); {_download_hint(model, default_hub_id, param)}")
    try:
        config = AutoConfig.from_pretrained(model, local_files_only=local_files_only)
    except (OSError, ValueError) as exc:
        raise RuntimeError(f"{param}={model!r} could not be loaded ({type(exc).__name__}: {str(exc)[:200]}); "
                           f"offline machines cannot reach the model hub: "
                           f"{_download_hint(model, default_hub_id, param)}") from exc
    if config.model_type not in expected_types:
        raise ValueError(f"{param}={model!r} is a {config.model_type!r} checkpoint, expected "
                         f"{' or '.join(repr(t) for t in expected_types)} (e.g. {default_hub_id})")
    return config


def load_pretrained(cls: Any, model: str, param: str, **kwargs: Any) -> Any:
    """``cls.from_pretrained`` with safetensors only, turning load errors into one-line RuntimeErrors."""
    try:
        return cls.from_pretrained(model, use_safetensors=True, **kwargs)
    except (OSError, ValueError) as exc:
        raise RuntimeError(f"{param}={model!r}: {cls.__name__} could not load safetensors weights "
                           f"({type(exc).__name__}: {str(exc)[:200]})") from exc


def writable(image: Any) -> Any:
    """``image``, copied if read-only (frames decoded from a bag are): torch warns on read-only arrays."""
    return image if image.flags.writeable else image.copy()


def check_phrases(phrases: Any) -> list[str]:
    """Return the phrases (unchanged, so labels match them exactly) or raise ``ValueError``."""
    if isinstance(phrases, str) or phrases is None:
        raise ValueError(f"phrases must be a list of strings, got {phrases!r}")
    out = list(phrases)
    if not out:
        raise ValueError("phrases is empty: give at least one query phrase")
    if any(not isinstance(p, str) or not p.strip() for p in out):
        raise ValueError(f"phrases must be non-empty strings, got {out!r}")
    return out


class SessionViews:
    """Read-only views of a transformers streaming video session (``self.session``), shared by the SAM2 /
    SAM3-tracker and the SAM3 video segmenters."""

    session: Any

    @property
    def frame_index(self) -> int:
        """Index the session gives the next frame (keeps increasing within a session)."""
        frames = self.session.processed_frames
        return len(frames) if frames is not None else 0

    @property
    def state_frames(self) -> int:
        """Frames whose pixels or per-object outputs the session still holds."""
        s = self.session
        held = {k for k, v in (s.processed_frames or {}).items() if v is not None}
        for out in s.output_dict_per_obj.values():
            held.update(out["cond_frame_outputs"])
            held.update(out["non_cond_frame_outputs"])
        return len(held)
