"""Video files (mp4, mov, mkv, avi, webm... anything PyAV/FFmpeg decodes) as an import source: RGB frames with the
container's presentation timestamps (``--fps`` when the stream has none)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from reisom_core.errors import InputError
from reisom_core.io.importers.source import ImportOptions, Source, SourceFrame

VIDEO_SUFFIXES = (".mp4", ".mov", ".mkv", ".avi", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".flv")


def _open(path: Path):
    import av

    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise InputError(f"video {path}: cannot be opened ({exc})") from exc
    if not container.streams.video:
        container.close()
        raise InputError(f"video {path}: has no video stream")
    return container


class VideoSource(Source):
    def __init__(self, path: Path, options: ImportOptions) -> None:
        container = _open(path)
        try:
            stream = container.streams.video[0]
            frames = int(stream.frames or 0) or None
            rate = float(stream.average_rate) if stream.average_rate else None
            first = next(self._decode(container, path), None)
        finally:
            container.close()
        if first is None:
            raise InputError(f"video {path}: no decodable frame")
        super().__init__(kind="video", path=path, num_frames=frames, width=first.rgb.shape[1],
                         height=first.rgb.shape[0], has_depth=False)
        self.details = {"codec": stream.codec_context.name, "average_rate": rate}
        if options.fps is None and first.stamp_ns is None:
            self.notes.append("the video stream has no timestamps")

    @staticmethod
    def _decode(container, path: Path) -> Iterator[SourceFrame]:
        import av

        stream = container.streams.video[0]
        i = 0
        try:
            for frame in container.decode(stream):
                stamp = None if frame.time is None else int(round(float(frame.time) * 1e9))
                yield SourceFrame(i, frame.to_ndarray(format="rgb24"), None, stamp, f"video {path}, frame {i}")
                i += 1
        except av.error.FFmpegError as exc:
            raise InputError(f"video {path}: frame {i} cannot be decoded ({exc})") from exc

    def frames(self) -> Iterator[SourceFrame]:
        container = _open(self.path)
        try:
            first_stamp = None
            for frame in self._decode(container, self.path):
                if frame.stamp_ns is not None:
                    first_stamp = frame.stamp_ns if first_stamp is None else first_stamp
                    frame.stamp_ns -= first_stamp  # streams may start at a non-zero pts; frame 0 at t = 0
                yield frame
        finally:
            container.close()


def open_video(path: Path, options: ImportOptions) -> Source:
    return VideoSource(path, options)
