#!/bin/sh
# Generate the certificates of a mapp cluster for zenoh TLS / mutual TLS (openssl only):
#   ca.crt  ca.key                     the cluster's certificate authority (keep ca.key offline)
#   router.crt router.key              the zenoh router(s): server and client auth (router mesh)
#   NAME.crt NAME.key  per client name  one identity per role (default: coordinator agent tracker
#                                      service client; `client`: for mapp submit and the others)
#
# usage: deploy/gen-certs.sh [OUTDIR]          (default OUTDIR: deploy/certs)
# environment:
#   MAPP_ROUTER_SANS   extra subjectAltNames of the router certificate, comma separated, e.g.
#                      "DNS:host-a.example.org,IP:10.0.0.5" (always included: DNS:router,
#                      DNS:localhost, IP:127.0.0.1) - every name clients put in a tls/ endpoint
#   MAPP_CLIENT_NAMES  client certificates to issue (space separated common names)
#   MAPP_CERT_DAYS     validity in days (default 365)
#   MAPP_KEY_OWNER     chown the client keys to this uid:gid (run as root), e.g. 10001:10001,
#                      the user of the mapp image, so that compose can mount them read-only
#
# An existing CA is reused and existing certificates are kept: delete a NAME.crt to reissue it.
# Private keys are written mode 0600; see deploy/README.md for giving the containers access.
set -eu

here=$(CDPATH= cd -- "$(dirname -- "$0")" && pwd)
out=${1:-$here/certs}
days=${MAPP_CERT_DAYS:-365}
clients=${MAPP_CLIENT_NAMES:-coordinator agent tracker service client}
router_sans="DNS:router,DNS:localhost,IP:127.0.0.1${MAPP_ROUTER_SANS:+,$MAPP_ROUTER_SANS}"

command -v openssl >/dev/null 2>&1 || { echo "gen-certs.sh: openssl not found" >&2; exit 2; }
mkdir -p "$out"
cd "$out"
umask 077
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT INT TERM

newkey() {  # EC P-256 key, PKCS#8 PEM (accepted by zenoh/rustls)
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
    chmod 600 "$1"
}

serial() { echo "0x$(openssl rand -hex 16)"; }

if [ ! -f ca.key ] || [ ! -f ca.crt ]; then
    newkey ca.key
    cat > "$work/ca.ext" <<EOF
basicConstraints = critical, CA:TRUE, pathlen:0
keyUsage = critical, keyCertSign, cRLSign
subjectKeyIdentifier = hash
EOF
    openssl req -new -key ca.key -subj "/CN=mapp-ca" -out "$work/ca.csr"
    openssl x509 -req -in "$work/ca.csr" -signkey ca.key -days "$days" -sha256 \
        -set_serial "$(serial)" -extfile "$work/ca.ext" -out ca.crt 2>/dev/null
    chmod 644 ca.crt
    echo "gen-certs.sh: new CA $out/ca.crt"
fi

issue() {  # issue NAME SANS EXTENDED_KEY_USAGE
    name=$1 sans=$2 eku=$3
    if [ -f "$name.crt" ] && [ -f "$name.key" ]; then
        echo "gen-certs.sh: keeping $out/$name.crt"
        return
    fi
    newkey "$name.key"
    cat > "$work/$name.ext" <<EOF
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature
extendedKeyUsage = $eku
subjectAltName = $sans
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
EOF
    openssl req -new -key "$name.key" -subj "/CN=$name" -out "$work/$name.csr"
    openssl x509 -req -in "$work/$name.csr" -CA ca.crt -CAkey ca.key -days "$days" -sha256 \
        -set_serial "$(serial)" -extfile "$work/$name.ext" -out "$name.crt" 2>/dev/null
    chmod 644 "$name.crt"
    openssl verify -CAfile ca.crt "$name.crt" >/dev/null
    echo "gen-certs.sh: issued $out/$name.crt (CN=$name, $sans)"
}

issue router "$router_sans" "serverAuth, clientAuth"
for client in $clients; do
    case $client in
        router|ca) echo "gen-certs.sh: client name '$client' is reserved" >&2; exit 2 ;;
    esac
    issue "$client" "DNS:$client" "clientAuth"
    if [ -n "${MAPP_KEY_OWNER:-}" ]; then
        chown "$MAPP_KEY_OWNER" "$client.key"
    fi
done
