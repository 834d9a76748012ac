"""A file's streams as the live session's listeners get them: one ``ImuSample`` per reading,
both sensors interleaved in time order."""

from __future__ import annotations

from threedarm_gui.core.samples import ImuSample, SensorStream


def live_samples(streams: dict[str, SensorStream]) -> list[ImuSample]:
    return sorted(
        (ImuSample(float(t), k, tuple(a), tuple(g), tuple(m))  # type: ignore[arg-type]
         for k, st in streams.items()
         for t, a, g, m in zip(st.t, st.acc, st.gyr, st.mag, strict=True)),
        key=lambda s: s.t,
    )  # fmt: skip
