#!/usr/bin/env bash
# Makes a site CA and the certificates the secure router setup needs
# (config/zenoh/router-secure.json5, client-tls.json5, docs/deployment.md):
#
#   scripts/make-certs.sh OUT_DIR ROUTER_HOST [NAME...]
#
# OUT_DIR/ca.crt, ca.key            the site CA (keep ca.key offline)
# OUT_DIR/router.crt, router.key    the router's, for ROUTER_HOST (DNS name or IP)
# OUT_DIR/NAME.crt, NAME.key        one client certificate per NAME, CN = NAME:
#                                   planner, operator, and each robot ID
# Default NAMEs: planner operator r1 r2. An existing CA in OUT_DIR is reused,
# so robots can be added later. Needs openssl. Certificates last 825 days.
set -euo pipefail

if [ $# -lt 2 ]; then
    sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
out=$1
host=$2
shift 2
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(planner operator r1 r2)
command -v openssl >/dev/null || { echo "make-certs: openssl not found" >&2; exit 1; }
for n in "${names[@]}"; do
    if ! [[ $n =~ ^[A-Za-z0-9_-]{1,64}$ ]] || [ "$n" = router ] || [ "$n" = ca ]; then
        echo "make-certs: \"$n\": a name is a robot ID or role, [A-Za-z0-9_-]{1,64}, not router or ca" >&2
        exit 2
    fi
done
mkdir -p "$out"
cd "$out"
umask 077

if [ ! -f ca.key ]; then
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes \
        -keyout ca.key -out ca.crt -days 825 -subj "/CN=ProAct site CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
    echo "made ca.crt"
fi

# leaf NAME EXT...: a key and a certificate signed by the CA.
leaf() {
    local name=$1 cn=$2 ext=$3
    openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes \
        -keyout "$name.key" -out "$name.csr" -subj "/CN=$cn" 2>/dev/null
    printf '%b' "$ext" > "$name.ext"
    openssl x509 -req -in "$name.csr" -CA ca.crt -CAkey ca.key -CAcreateserial \
        -out "$name.crt" -days 825 -extfile "$name.ext" 2>/dev/null
    rm -f "$name.csr" "$name.ext"
    echo "made $name.crt (CN=$cn)"
}

if [[ $host =~ ^[0-9.]+$ || $host == *:* ]]; then
    san="IP:$host"
else
    san="DNS:$host"
fi
leaf router router "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\nsubjectAltName=$san\n"
for n in "${names[@]}"; do
    leaf "$n" "$n" "basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=clientAuth\n"
done
chmod 644 ./*.crt
