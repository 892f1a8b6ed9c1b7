"""Run MediaPipe Face Mesh on a video or on images and write the landmarks as a MediaPipe ``.npz``.

A script for the MediaPipe tool environment, not a crossmap module: MediaPipe's Face Mesh
solution (``mediapipe.solutions``, up to 0.10.21, which bundles its landmark model) pins
numpy < 2, so it lives in a virtual environment of its own (``make mediapipe`` makes
``.tools/mediapipe-venv``) and this file imports nothing but numpy, OpenCV and MediaPipe.
``crossmap track`` runs it with that environment's interpreter::

    python mediapipe_worker.py VIDEO_OR_IMAGES... --out CLIP.npz [--fps 25]

The output holds ``landmarks (n_frames, 478, 3)`` (NaN where no face was found), ``fps`` and
``size`` (width, height), the layout :mod:`crossmap.io.mediapipe` reads.
"""

import argparse
import os
import sys


def _frames(inputs):
    """(fps or None, iterator of BGR images) for one video or a list of image files."""
    import cv2

    if len(inputs) == 1 and not inputs[0].lower().endswith((".png", ".jpg", ".jpeg", ".bmp")):
        video = cv2.VideoCapture(inputs[0])
        if not video.isOpened():
            raise SystemExit(f"mediapipe_worker: cannot open the video {inputs[0]}")
        fps = video.get(cv2.CAP_PROP_FPS) or None

        def read():
            while True:
                ok, image = video.read()
                if not ok:
                    return
                yield image
        return fps, read()
    return None, (cv2.imread(p) for p in inputs)


def track(inputs, *, refine=True, min_confidence=0.5):
    """Landmarks (n_frames, 478 or 468, 3), the video's fps (None for images) and the image size."""
    import cv2
    import mediapipe as mp
    import numpy as np

    fps, images = _frames(inputs)
    n = 478 if refine else 468
    out, size = [], None
    with mp.solutions.face_mesh.FaceMesh(static_image_mode=False, max_num_faces=1, refine_landmarks=refine,
                                         min_detection_confidence=min_confidence,
                                         min_tracking_confidence=min_confidence) as mesh:
        for image in images:
            if image is None:
                raise SystemExit("mediapipe_worker: an image could not be read")
            size = (image.shape[1], image.shape[0])
            result = mesh.process(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
            if result.multi_face_landmarks:
                lm = result.multi_face_landmarks[0].landmark
                out.append([(p.x, p.y, p.z) for p in lm])
            else:
                out.append([(np.nan, np.nan, np.nan)] * n)
    return np.asarray(out, dtype=np.float64).reshape(-1, n, 3), fps, size


def main(argv=None):
    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("inputs", nargs="+", help="one video, or image files in frame order")
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--fps", type=float, help="frame rate (images; overrides the video's)")
    p.add_argument("--no-iris", action="store_true", help="468 landmarks instead of 478")
    args = p.parse_args(argv)
    landmarks, fps, size = track(args.inputs, refine=not args.no_iris)
    fps = args.fps or fps
    if not fps:
        raise SystemExit("mediapipe_worker: images carry no frame rate; pass --fps")
    if size is None:
        raise SystemExit("mediapipe_worker: no frame was read")
    tmp = args.out + ".part.npz"
    np.savez_compressed(tmp, landmarks=landmarks, fps=np.float64(fps), size=np.asarray(size, dtype=np.int64))
    os.replace(tmp, args.out)
    lost = int(np.isnan(landmarks[:, 0, 0]).sum())
    print(f"mediapipe_worker: {len(landmarks)} frames, face lost in {lost}", file=sys.stderr)


if __name__ == "__main__":
    main()
