"""HTML of the console's text panels (pure: strings from state, no viser).

Every visible element carries an ``id`` or ``data-*`` attribute so a browser test (or a person
with the inspector) can find it.
"""

from __future__ import annotations

from collections.abc import Sequence
from html import escape

from .badge import Badge
from .health_board import ServiceRow
from .history import Entry, source_label
from .rates import RateCheck
from .skeleton import NudgeTarget

RATE_COLORS = {"ok": "#2f9e44", "low": "#f08c00", "high": "#f08c00", "silent": "#e03131", "on-demand": "#495057"}
STATE_COLORS = {"ok": "#2f9e44", "starting": "#1971c2", "degraded": "#f08c00", "error": "#e03131",
                "stale": "#f08c00", "no health": "#f08c00", "down": "#868e96"}


def badge_html(b: Badge) -> str:
    contact = ("unknown" if b.contact is None else "CONTACT" if b.contact else "no contact")
    contact_color = "#868e96" if b.contact is None else "#e8590c" if b.contact else "#2f9e44"
    pulse = "outline:3px dashed #e03131;" if b.estop_unconfirmed else ""
    return (
        f'<div id="mode-badge" data-mode="{b.mode}" style="background:{b.color};color:white;'
        f'font-weight:700;font-size:1.4em;text-align:center;padding:8px;border-radius:6px;{pulse}">'
        f'{escape(b.label)}</div>'
        f'<div id="mode-detail" style="font-size:0.85em;margin:4px 0">{escape(b.detail)}</div>'
        f'<div id="contact" data-contact="{contact}" style="display:inline-block;padding:2px 8px;'
        f'border-radius:10px;background:{contact_color};color:white;font-size:0.85em">contact: {contact}</div>')


def _entry_html(e: Entry) -> str:
    label = source_label(e)
    source = f' <i class="history-source">({escape(label)})</i>' if label else ""
    mark = "🎤 " if e.spoken else "&gt; "
    head = f'<b>{mark}{escape(e.text)}</b>{source}'
    if e.status == "parsed":
        body = f'<span style="color:#2f9e44">✔ {escape(e.describe)}</span>'
    elif e.status == "rejected":
        sugg = ""
        if e.suggestions:
            sugg = ('<br><span style="font-size:0.85em">try: '
                    + ", ".join(f"“{escape(s)}”" for s in e.suggestions) + "</span>")
        body = f'<span style="color:#e03131">✘ rejected: {escape(e.reason)}</span>{sugg}'
    elif e.status == "no reply":
        body = '<span style="color:#f08c00">no reply from the speech service (is it running?)</span>'
    else:
        body = '<span style="color:#868e96">sent, waiting for the parse…</span>'
    origin = "spoken" if e.spoken else "external" if e.external else "typed"
    return (f'<div class="history-entry" data-status="{e.status}" data-source="{origin}" style="border-bottom:1px solid #dee2e6;'
            f'padding:3px 0">{head}<br>{body}</div>')


def history_html(entries: Sequence[Entry], limit: int = 8) -> str:
    if not entries:
        return '<div id="history" style="color:#868e96">No commands yet. Type one above, e.g. <code>open left hand</code>.</div>'
    return '<div id="history">' + "".join(_entry_html(e) for e in list(entries)[:limit]) + "</div>"


def _rate(r: RateCheck) -> str:
    exp = f"/{r.expected_hz:g}" if r.expected_hz is not None else ""
    return (f'<span title="{escape(r.suffix)}: {r.status}" style="color:{RATE_COLORS[r.status]}">'
            f'{escape(r.suffix)} {r.measured_hz:.1f}{exp} Hz</span>')


def services_html(rows: Sequence[ServiceRow]) -> str:
    out = ['<table id="services" style="width:100%;font-size:0.8em;border-collapse:collapse">',
           "<tr><th align=left>service</th><th align=left>state</th><th align=left>rates (measured/expected)</th>"
           "<th align=right>errors</th></tr>"]
    for r in rows:
        dot = "●" if r.alive else "○"
        rates = "<br>".join([*("in " + _rate(x) for x in r.rates_in), *("out " + _rate(x) for x in r.rates_out)])
        errs = ", ".join(f"{escape(k)}={v}" for k, v in r.error_detail if v)
        msg = f"<br><i>{escape(r.message)}</i>" if r.message else ""
        out.append(
            f'<tr data-service="{escape(r.service)}" data-state="{escape(r.state)}" style="border-top:1px solid #dee2e6">'
            f'<td valign=top>{escape(r.service)}</td>'
            f'<td valign=top style="color:{STATE_COLORS.get(r.state, "#495057")}">{dot} {escape(r.state)}{msg}</td>'
            f'<td valign=top>{rates or "—"}</td>'
            f'<td valign=top align=right title="{errs}" style="color:{"#e03131" if r.errors else "inherit"}">{r.errors}</td></tr>')
    out.append("</table>")
    return "".join(out)


def nudges_html(targets: Sequence[NudgeTarget], selected: str | None) -> str:
    if not targets:
        return '<div id="nudges" style="color:#868e96;font-size:0.85em">no active nudges</div>'
    items = "".join(f"<li>{escape(t.describe())}{' (selected)' if t.descriptor == selected else ''}</li>"
                    for t in targets)
    return f'<div id="nudges" style="font-size:0.85em">active nudges:<ul style="margin:0">{items}</ul></div>'


def collision_html(pair: tuple[str, str] | None, distance: float | None, warn: bool) -> str:
    if pair is None or distance is None:
        return '<div id="collision" style="font-size:0.85em;color:#868e96">nearest pair: unknown</div>'
    color = "#e03131" if warn else "#495057"
    return (f'<div id="collision" data-warn="{str(warn).lower()}" style="font-size:0.85em;color:{color}">'
            f'nearest pair: {escape(pair[0])} ↔ {escape(pair[1])}: {100 * distance:.1f} cm</div>')


def control_html(who: str | None) -> str:
    """Who is in control (``data-holder`` is empty when nobody is)."""
    if who is None:
        return ('<div id="control" data-holder="" style="font-size:0.85em;color:#868e96">'
                "Nobody is in control: watching only (the e-stop works for everyone)</div>")
    return (f'<div id="control" data-holder="{escape(who)}" style="font-size:0.85em;color:#1971c2">'
            f"In control: <b>{escape(who)}</b></div>")
