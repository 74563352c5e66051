#!/usr/bin/env bash
# slurm_local.sh: a real one-node Slurm cluster on localhost, for CI (Debian/Ubuntu, as root).
#
#   bash scripts/slurm_local.sh up      # install if needed, start, wait until the node is idle
#   bash scripts/slurm_local.sh status  # sinfo; exit 0 if up, 1 if not
#   bash scripts/slurm_local.sh env     # print the export line a caller needs
#   bash scripts/slurm_local.sh down    # stop everything `up` started, remove the scratch dir
#
# Callers (sbatch, squeue, sacct, submitit) need only:  export SLURM_CONF=$DIR/etc/slurm.conf
# (`up` and `env` print that line on stdout; everything else goes to stderr, so
#  `eval "$(bash scripts/slurm_local.sh up)"` works.)
#
# Everything lives in one scratch dir ($SLURM_LOCAL_DIR, default /tmp/gazebench-slurm) and
# nothing under /etc is touched: a private munged (own key and socket), a private MariaDB
# (unix socket only, no TCP port) behind slurmdbd so that `sacct` works (submitit polls job
# states with sacct), slurmctld and slurmd. All run as root; no cgroup plugins (containers).
set -euo pipefail

DIR=${SLURM_LOCAL_DIR:-/tmp/gazebench-slurm}
export PATH=$PATH:/usr/sbin:/sbin
export SLURM_CONF=$DIR/etc/slurm.conf
export MYSQL_UNIX_PORT=$DIR/run/mysqld.sock   # libmariadb (slurmdbd, mariadb-admin) finds our server here
MUNGE_SOCK=$DIR/run/munge.socket
HOST=$(hostname -s)
PKGS=(slurm-wlm slurmdbd munge mariadb-server)

log() { echo "slurm_local: $*" >&2; }

# pid_of NAME: print the pid from $DIR/run/NAME.pid if that process is alive.
pid_of() {
  local f=$DIR/run/$1.pid
  [ -s "$f" ] && kill -0 "$(cat "$f")" 2>/dev/null && cat "$f"
}

any_alive() {
  local p
  for p in "$@"; do kill -0 "$p" 2>/dev/null && return 0; done
  return 1
}

# stop NAME...: SIGTERM the daemons behind their pid files, SIGKILL what is left after 10 s.
stop() {
  local pids=() d p _
  for d in "$@"; do p=$(pid_of "$d") && pids+=("$p"); done
  [ ${#pids[@]} -gt 0 ] || return 0
  kill "${pids[@]}" 2>/dev/null || true
  for _ in $(seq 50); do any_alive "${pids[@]}" || return 0; sleep 0.2; done
  kill -9 "${pids[@]}" 2>/dev/null || true
}

# is_up: both slurm daemons alive and the node usable.
is_up() {
  pid_of slurmctld >/dev/null && pid_of slurmd >/dev/null &&
    timeout 10 sinfo -h -n "$HOST" -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated|completing)$'
}

# wait_for SECONDS WHAT CMD...: poll CMD until it succeeds; else print the logs' tails and fail.
wait_for() {
  local end=$((SECONDS + $1)) what=$2
  shift 2
  while ! "$@" >/dev/null 2>&1; do
    if [ "$SECONDS" -ge "$end" ]; then
      log "ERROR: timed out waiting for $what. Log tails:"
      for f in "$DIR"/log/*.log; do echo "==> $f <=="; tail -n 25 "$f"; done >&2
      stop slurmd slurmctld slurmdbd mysqld munged
      log "daemons stopped; logs kept in $DIR/log ('down' removes them)"
      exit 1
    fi
    sleep 0.2
  done
}

install_pkgs() {
  command -v slurmctld >/dev/null && command -v slurmdbd >/dev/null &&
    command -v mariadbd >/dev/null && command -v munged >/dev/null && return 0
  log "installing ${PKGS[*]} with apt-get (log: $DIR/log/apt.log)"
  export DEBIAN_FRONTEND=noninteractive
  local apt=(apt-get install -y -q --no-install-recommends "${PKGS[@]}")
  # Try with the package lists as they are; refresh them only if that fails.
  "${apt[@]}" >"$DIR/log/apt.log" 2>&1 ||
    { apt-get update -q >>"$DIR/log/apt.log" 2>&1 && "${apt[@]}" >>"$DIR/log/apt.log" 2>&1; } ||
    { tail -n 30 "$DIR/log/apt.log" >&2; log "ERROR: apt-get install failed"; exit 1; }
}

write_conf() {
  # Node line as slurmd itself detects the hardware, RealMemory lowered to 90 % of what it sees.
  local node mem
  if node=$(slurmd -C 2>/dev/null | grep -m1 '^NodeName='); then
    mem=${node##*RealMemory=}
    node="${node% RealMemory=*} RealMemory=$((mem * 9 / 10))"
  else
    mem=$(free -m | awk '/^Mem:/ {print $2}')
    node="NodeName=$HOST CPUs=$(nproc) RealMemory=$((mem * 9 / 10))"
  fi
  cat >"$SLURM_CONF" <<EOF
ClusterName=gazebench
SlurmctldHost=$HOST(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCK
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/run/slurmctld.pid
SlurmdPidFile=$DIR/run/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
# No cgroups: they do not work in containers.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
ReturnToService=2
# Accounting through slurmdbd, so that sacct (and submitit, which polls sacct) works.
# AccountingStoragePass names the munge socket for the slurmdbd connection: that
# connection ignores AuthInfo and would otherwise look for /run/munge/munge.socket.2.
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePass=$MUNGE_SOCK
# A plain-text record of finished jobs as well (also readable with sacct --completion).
JobCompType=jobcomp/filetxt
JobCompLoc=$DIR/log/jobcomp.txt
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
  # slurmdbd reads slurmdbd.conf from the directory of $SLURM_CONF; it must be 0600.
  (umask 077 && cat >"$DIR/etc/slurmdbd.conf" <<EOF
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCK
DbdHost=localhost
SlurmUser=root
PidFile=$DIR/run/slurmdbd.pid
LogFile=$DIR/log/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageUser=root
StorageLoc=slurm_acct_db
EOF
  )
}

up() {
  if is_up; then
    log "already up"
    echo "export SLURM_CONF=$SLURM_CONF"
    return 0
  fi
  down 2>/dev/null # clear leftovers of a half-started or crashed cluster
  mkdir -p "$DIR"/{etc,run,log,state,spool,munge,mysql}
  chmod 755 "$DIR" "$DIR/run" # munged insists its socket dir be world-searchable
  chmod 700 "$DIR/munge"
  install_pkgs

  # munge: a private key (root, 0400) and socket; munged runs as root, as slurm does here.
  dd if=/dev/urandom of="$DIR/munge/munge.key" bs=1024 count=1 status=none
  chmod 400 "$DIR/munge/munge.key"
  munged --key-file="$DIR/munge/munge.key" --socket="$MUNGE_SOCK" --seed-file="$DIR/munge/seed" \
    --pid-file="$DIR/run/munged.pid" --log-file="$DIR/log/munged.log" </dev/null >/dev/null 2>&1
  wait_for 10 munged munge --socket="$MUNGE_SOCK" -n

  # MariaDB for slurmdbd: own datadir, unix socket only, small InnoDB files; root logs in
  # by unix-socket auth (slurmdbd runs as root).
  local db=(--no-defaults --user=root --datadir="$DIR/mysql" --innodb-log-file-size=8M)
  mariadb-install-db "${db[@]}" --skip-test-db --auth-root-authentication-method=socket \
    >"$DIR/log/mysqld-init.log" 2>&1
  setsid -f mariadbd "${db[@]}" --socket="$MYSQL_UNIX_PORT" --skip-networking \
    --innodb-buffer-pool-size=64M --pid-file="$DIR/run/mysqld.pid" --log-error="$DIR/log/mysqld.log" \
    </dev/null >/dev/null 2>&1
  wait_for 30 MariaDB mariadb-admin --no-defaults -S "$MYSQL_UNIX_PORT" -uroot --connect-timeout=2 ping

  write_conf
  slurmdbd </dev/null >>"$DIR/log/slurmdbd.log" 2>&1
  wait_for 30 slurmdbd timeout 10 sacctmgr -n list cluster
  slurmctld </dev/null >>"$DIR/log/slurmctld.log" 2>&1
  slurmd </dev/null >>"$DIR/log/slurmd.log" 2>&1
  wait_for 60 "node $HOST to be idle" is_up
  # slurmctld adds its cluster to the accounting database on first start; wait for that too.
  wait_for 30 "cluster registration in slurmdbd" \
    bash -c 'timeout 10 sacctmgr -n -P list cluster format=cluster | grep -qx gazebench'
  sinfo >&2
  log "up (logs in $DIR/log). Callers need:"
  echo "export SLURM_CONF=$SLURM_CONF"
}

down() {
  if pid_of slurmctld >/dev/null; then # cancel jobs so that no job step outlives slurmd
    timeout 10 scancel -p debug 2>/dev/null || true
    for _ in $(seq 50); do [ -z "$(timeout 5 squeue -h 2>/dev/null)" ] && break; sleep 0.2; done
  fi
  stop slurmd slurmctld slurmdbd mysqld munged # all at once: nothing needs saving
  rm -rf "$DIR"
  log "down"
}

status() {
  if is_up; then
    sinfo
  else
    log "not up"
    return 1
  fi
}

case ${1:-} in
  up) up ;;
  down) down ;;
  status) status ;;
  env) echo "export SLURM_CONF=$SLURM_CONF" ;;
  *) echo "usage: $0 up|down|status|env" >&2; exit 2 ;;
esac
