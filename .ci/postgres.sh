#!/usr/bin/env bash
# Install (from Debian's packages) and start a local PostgreSQL server with a role and database for the search
# tests; prints the storage URL. Needs root, as CI has.
set -euo pipefail
if ! command -v pg_lsclusters >/dev/null 2>&1; then
  apt-get update -qq >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >&2
fi
read -r version cluster _ < <(pg_lsclusters -h | head -n 1) || true
if [ -z "${version:-}" ]; then
  version=$(ls /usr/lib/postgresql | sort -n | tail -n 1) && cluster=main
  pg_createcluster "$version" "$cluster" >&2
fi
pg_ctlcluster "$version" "$cluster" start >&2 || pg_ctlcluster "$version" "$cluster" status >&2
port=$(pg_lsclusters -h | awk -v v="$version" -v c="$cluster" '$1 == v && $2 == c {print $3}')
runuser -u postgres -- psql -q -p "$port" -tc "SELECT 1 FROM pg_roles WHERE rolname = 'autorl'" | grep -q 1 \
  || runuser -u postgres -- psql -q -p "$port" -c "CREATE ROLE autorl LOGIN PASSWORD 'autorl'" >&2
runuser -u postgres -- psql -q -p "$port" -tc "SELECT 1 FROM pg_database WHERE datname = 'autorl'" | grep -q 1 \
  || runuser -u postgres -- psql -q -p "$port" -c "CREATE DATABASE autorl OWNER autorl" >&2
echo "postgresql://autorl:autorl@127.0.0.1:${port}/autorl"
