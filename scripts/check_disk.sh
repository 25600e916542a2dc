#!/bin/sh
# check_disk.sh GB DIR... : exit 1, saying where and how much, unless each DIR's file system
# has GB gigabytes free (the first install of .venv; see the Makefile).
need_gb=$1; shift
status=0
for dir in "$@"; do
  free_kb=$(df -Pk "$dir" | awk 'NR == 2 { print $4 }')
  if [ -z "$free_kb" ]; then
    echo "check_disk: cannot read the free space of $dir" >&2; status=1; continue
  fi
  if [ "$free_kb" -lt $((need_gb * 1024 * 1024)) ]; then
    echo "error: installing .venv needs about $need_gb GB free on $dir's file system; it has" \
         "$((free_kb / 1024 / 1024)) GB (torch and torchvision take 5.6 GB). Free some space, or set" \
         "TMPDIR to a roomier disk for pip's unpacking; INSTALL_NEEDS_GB=N changes the bar." >&2
    status=1
  fi
done
exit $status
