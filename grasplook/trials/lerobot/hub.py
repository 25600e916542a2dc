"""``--push-to-hub``: upload a finished export with huggingface_hub (thin, not tested here:
it needs a network and a logged-in user, ``huggingface-cli login``).

lerobot finds a dataset's files on the Hub by the codebase version tag, so the upload is
tagged "v3.0" as lerobot's own ``push_to_hub`` does.
"""

from __future__ import annotations

from pathlib import Path

from grasplook.trials.lerobot.errors import ExportError
from grasplook.trials.lerobot.layout import CODEBASE_VERSION


def push_to_hub(root: Path, repo_id: str, private: bool = False) -> str:
    """Upload ``root`` as dataset ``repo_id``; returns its URL. ExportError when the package
    is missing or the user is not logged in."""
    try:
        from huggingface_hub import HfApi
    except ImportError as exc:
        raise ExportError("--push-to-hub needs huggingface_hub (not in the lerobot extra): "
                          "pip install huggingface_hub") from exc
    api = HfApi()
    try:
        api.whoami()
    except Exception as exc:  # noqa: BLE001 — its error types vary by version; the text says enough
        raise ExportError(f"--push-to-hub: not logged in to the Hugging Face Hub ({exc}); "
                          "run `huggingface-cli login` first") from exc
    api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
    api.upload_folder(repo_id=repo_id, repo_type="dataset", folder_path=str(root))
    api.create_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset", exist_ok=True)
    return f"https://huggingface.co/datasets/{repo_id}"
