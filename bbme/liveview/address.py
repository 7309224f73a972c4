"""The address a live view listens on: the loopback unless explicitly asked otherwise."""

from __future__ import annotations

import ipaddress

__all__ = ["parse_address", "is_loopback", "DEFAULT_ADDRESS"]

DEFAULT_ADDRESS = "127.0.0.1:8080"


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_address(text: str, *, allow_any: bool = False) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8080`` for IPv6, ``:8080`` or ``8080`` for the loopback) as (host, port).

    Parameters
    ----------
    text : str
        The address; port 0 lets the system choose a free port.
    allow_any : bool, keyword-only
        Allow a host that is not the loopback (anyone who can reach it
        sees the camera); refused otherwise.

    Raises
    ------
    ValueError
        Naming the address and what is wrong with it.
    """
    if not isinstance(text, str):
        raise TypeError(f"address must be a string HOST:PORT, got {type(text).__name__} {text!r}")
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "", text
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    host = host or "127.0.0.1"
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"address must be HOST:PORT with a port 0..65535, got {text!r}")
    if not allow_any and not is_loopback(host):
        raise ValueError(f"address {text!r} is not the loopback: anyone who can reach {host} would see the "
                         f"camera; to serve there anyway, say so explicitly (--serve-any)")
    return host, int(port_text)
