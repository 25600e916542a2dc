#!/bin/sh
# check_disk.sh GB DIR... : exit 1, saying where and how much, unless each DIR's file system
# has GB gigabytes free (the first install of .venv; see the Makefile). Folders on one file
# system are checked once.
need_gb=$1; shift
status=0
seen=" "
for dir in "$@"; do
  line=$(df -Pk "$dir" 2>/dev/null | awk 'NR == 2 { print $4, $6 }')
  free_kb=${line%% *}; mount=${line#* }
  if [ -z "$line" ]; then
    echo "check_disk: cannot read the free space of $dir" >&2; status=1; continue
  fi
  case "$seen" in *" $mount "*) continue ;; esac
  seen="$seen$mount "
  if [ "$free_kb" -lt $((need_gb * 1024 * 1024)) ]; then
    echo "error: installing .venv needs about $need_gb GB free on $dir's file system; it has" \
         "$((free_kb / 1024 / 1024)) GB (torch and torchvision take 5.6 GB). Free some space, or set" \
         "TMPDIR to a roomier disk for pip's unpacking; INSTALL_NEEDS_GB=N changes the bar." >&2
    status=1
  fi
done
exit $status
