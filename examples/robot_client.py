"""A robot client of the REST API: ask for grasps of a named object, take the best one in the base frame.

    lgrasp6d serve scenes/ &            # or lgrasp6d-viewer scenes/ (the API starts beside it)
    python examples/robot_client.py --wait 120 --scene synth-0-000000 --prompt "Grasp the red box"

Only the standard library: copy it onto the robot PC. ``--points FILE.npy`` uploads your own
``(N, 3|6)`` cloud (camera frame, metres) instead of naming a served scene. ``--token-file`` sends
the service's bearer token. ``--wait S`` waits up to S seconds for a service that is still starting
(loading the model takes several seconds), as a robot PC booting beside the service must.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path


def _post(url: str, body: bytes, content_type: str, token: str | None) -> dict:
    headers = {"Content-Type": content_type}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    request = urllib.request.Request(url, data=body, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=120) as r:
            return json.load(r)
    except urllib.error.HTTPError as exc:  # the service answers errors as {"detail": ...}
        raise SystemExit(f"robot_client: {exc.code} from the service: {exc.read().decode(errors='replace')[:300]}") from None


def _wait_until_up(url: str, seconds: float) -> None:
    """Poll ``GET /healthz`` until the service answers (any HTTP status) or ``seconds`` have passed."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            with urllib.request.urlopen(f"{url}/healthz", timeout=5):
                return
        except urllib.error.HTTPError:
            return  # it answers (e.g. 401 without the token): up
        except OSError as exc:
            if time.monotonic() >= deadline:
                raise SystemExit(f"robot_client: no service at {url} after {seconds:g} s: {exc}") from None
            time.sleep(0.5)


def _multipart(params: dict, points: Path) -> tuple[bytes, str]:
    boundary = uuid.uuid4().hex
    parts = [f'--{boundary}\r\nContent-Disposition: form-data; name="params"\r\n\r\n{json.dumps(params)}\r\n'.encode(),
             f'--{boundary}\r\nContent-Disposition: form-data; name="points"; filename="{points.name}"\r\n'
             "Content-Type: application/octet-stream\r\n\r\n".encode() + points.read_bytes() + b"\r\n",
             f"--{boundary}--\r\n".encode()]
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="http://127.0.0.1:8000", help="the service (default http://127.0.0.1:8000)")
    ap.add_argument("--prompt", required=True, help="what to grasp")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--scene", help="a scene of the served dataset")
    where.add_argument("--points", help="upload this .npy cloud instead")
    ap.add_argument("--n", type=int, default=16, help="grasps to ask for (default 16)")
    ap.add_argument("--token-file", help="file holding the service's bearer token")
    ap.add_argument("--wait", type=float, default=0.0, metavar="S",
                    help="wait up to S seconds for a service that is still starting (default 0: ask at once)")
    args = ap.parse_args()
    if args.wait > 0:
        _wait_until_up(args.url, args.wait)
    token = Path(args.token_file).read_text().strip() if args.token_file else None
    params = {"prompt": args.prompt, "n": args.n}
    if args.scene:
        answer = _post(f"{args.url}/detect", json.dumps({**params, "scene_id": args.scene}).encode(), "application/json", token)
    else:
        body, ctype = _multipart(params, Path(args.points))
        answer = _post(f"{args.url}/detect", body, ctype, token)
    grasps = answer["grasps"]
    best = grasps[0]
    if not best["passed"]:
        print(f"no grasp passes the checks: {best['reason']}", file=sys.stderr)
        return 1
    print(json.dumps({"passed": answer["passed"], "of": len(grasps), "evaluator": answer["evaluator"],
                      "best": {k: best[k] for k in ("rank", "score", "width", "reason", "pose", "pose_base")}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
