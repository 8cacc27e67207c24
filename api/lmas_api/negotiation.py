"""Content negotiation: the media type to answer with, from an Accept header or a `format=`
parameter (as SPARQLWrapper and Fuseki send it)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping


def accepted(accept: str) -> list[str]:
    """Media ranges of an Accept header, best first (q-value, then specificity, then order)."""
    ranges = []
    for i, part in enumerate(accept.split(",")):
        pieces = [p.strip() for p in part.split(";")]
        media = pieces[0].lower()
        if not media:
            continue
        q = 1.0
        for p in pieces[1:]:
            if p.startswith("q="):
                try:
                    q = float(p[2:])
                except ValueError:
                    q = 0.0
        if q > 0:
            specificity = 0 if media == "*/*" else 1 if media.endswith("/*") else 2
            ranges.append((-q, -specificity, i, media))
    return [m for *_, m in sorted(ranges)]


def negotiate(
    accept: str,
    fmt: str | None,
    offered: Iterable[str],
    default: str,
    names: Mapping[str, str],
) -> str | None:
    """The media type to answer with, or None when nothing acceptable is offered. A
    `format=` value `fmt` (a name in `names`, or a media type) that is offered wins."""
    offered = list(offered)
    if fmt:
        wanted = names.get(fmt.lower(), fmt.lower())
        if wanted in offered:
            return wanted
    ranges = accepted(accept) if accept.strip() else ["*/*"]
    for media in ranges:
        if media == "*/*":
            return default
        if media.endswith("/*"):
            major = media[:-1]
            hit = default if default.startswith(major) else None
            hit = hit or next((o for o in offered if o.startswith(major)), None)
            if hit:
                return hit
        elif media in offered:
            return media
    return None
