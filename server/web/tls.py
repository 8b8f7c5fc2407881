"""A self-signed certificate for ``svbrdf serve --https``.

Phones grant camera access only to secure contexts (HTTPS, or localhost), so
serving the page on the LAN needs TLS. :func:`ensure_certificate` writes an
ECDSA P-256 key and a certificate valid for ``localhost``, ``127.0.0.1``,
this host's name and its LAN addresses into ``<data_dir>/tls/``, and reuses
them while they are valid and cover the same names. The phone shows a warning
once; compare the SHA-256 fingerprint the server prints with the one the
browser shows before accepting.
"""

from __future__ import annotations

import datetime
import fcntl
import ipaddress
import socket
import struct
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

VALID_DAYS = 825
"""Validity of a generated certificate (the longest Apple devices accept)."""


def lan_addresses():
    """IPv4 addresses of this host's non-loopback interfaces (read locally, no traffic sent)."""
    found = set()
    try:
        for _, name in socket.if_nameindex():
            if name == "lo":
                continue
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                try:
                    packed = fcntl.ioctl(s.fileno(), 0x8915, struct.pack("256s", name[:15].encode()))  # SIOCGIFADDR
                except OSError:
                    continue
                found.add(socket.inet_ntoa(packed[20:24]))
    except (OSError, AttributeError):
        pass
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET):
            found.add(info[4][0])
    except OSError:
        pass
    return sorted(a for a in found if not ipaddress.ip_address(a).is_loopback)


def _names(extra_hosts):
    dns = sorted({"localhost", socket.gethostname(), *[h for h in extra_hosts if not _is_ip(h)]})
    ips = sorted({"127.0.0.1", *lan_addresses(), *[h for h in extra_hosts if _is_ip(h)]})
    return dns, ips


def _is_ip(text):
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True


def fingerprint(cert_path):
    """SHA-256 fingerprint of a PEM certificate, as colon-separated hex."""
    cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    return ":".join(f"{b:02X}" for b in cert.fingerprint(hashes.SHA256()))


def _covers(cert_path, dns, ips, now):
    try:
        cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except (OSError, ValueError, x509.ExtensionNotFound):
        return False
    have_dns = set(san.get_values_for_type(x509.DNSName))
    have_ips = {str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
    fresh = cert.not_valid_after_utc - now > datetime.timedelta(days=7)
    return fresh and set(dns) <= have_dns and set(ips) <= have_ips


def ensure_certificate(folder, *, hosts=()):
    """Create (or reuse) a self-signed certificate and key.

    Parameters
    ----------
    folder : str or Path
        Where ``cert.pem`` and ``key.pem`` live (created, key mode 0600).
    hosts : sequence of str
        More host names or IP addresses the certificate must cover (e.g. the
        ``--host`` the server binds).

    Returns
    -------
    (cert_path, key_path) : tuple of Path
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cert_path, key_path = folder / "cert.pem", folder / "key.pem"
    dns, ips = _names([h for h in hosts if h not in ("0.0.0.0", "::", "")])
    now = datetime.datetime.now(datetime.timezone.utc)
    if key_path.is_file() and _covers(cert_path, dns, ips, now):
        return cert_path, key_path
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"svbrdf on {socket.gethostname()}"),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "svbrdf capture (self-signed)")])
    san = x509.SubjectAlternativeName([x509.DNSName(d) for d in dns]
                                      + [x509.IPAddress(ipaddress.ip_address(i)) for i in ips])
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(san, critical=False)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
            .sign(key, hashes.SHA256()))
    key_path.touch(mode=0o600)
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return cert_path, key_path
