# shellcheck shell=bash
# Sourced by setup.sh and build.sh: long steps report progress on one line, not one line per item.
#   progress LABEL   reads "[k/n] text" lines (ninja) and "dlstatus:|pmstatus:" lines (apt's
#                    Status-Fd) on stdin. On a terminal it rewrites one line in place; in a log it
#                    prints a line at each further 10 % and every 30 s at most once, so a first
#                    build leaves about a dozen lines. Every other line (errors, warnings) passes through.
progress() {
  local tty=0 unbuffered=()
  [ -t 2 ] && tty=1
  # mawk (Debian's awk) reads a pipe in 4 KiB blocks unless told otherwise: progress would lag.
  awk -W version 2>&1 | grep -q mawk && unbuffered=(-W interactive)
  awk "${unbuffered[@]}" -v label="$1" -v tty="$tty" '
    function show(kind, pct, text,   now, line) {
      now = systime()
      line = sprintf("%s: %3d %%  %s", label, pct, text)
      if (tty) {
        printf "\r\033[K%s", substr(line, 1, 100) > "/dev/stderr"
        shown = 1
      } else if (pct >= next_pct[kind] || (now - last >= 30 && pct > last_pct[kind])) {
        print substr(line, 1, 120) > "/dev/stderr"
        while (next_pct[kind] <= pct) next_pct[kind] += 10
        last = now; last_pct[kind] = pct
      }
      fflush("/dev/stderr")
    }
    BEGIN { last = systime() }  # next_pct[kind] and last_pct[kind] start at 0 and "" (< any pct)
    match($0, /^\[[0-9]+\/[0-9]+\] /) {
      split(substr($0, 2, RLENGTH - 3), kn, "/")
      text = substr($0, RLENGTH + 1); sub(/^(Building [A-Z]+ object|Linking [A-Z]+ [a-z ]+|Generating) /, "", text)
      show("ninja", int(100 * kn[1] / kn[2]), "[" kn[1] "/" kn[2] "] " text)
      next
    }
    /^(dlstatus|pmstatus):/ {
      n = split($0, f, ":")
      msg = f[4]; for (i = 5; i <= n; ++i) msg = msg ":" f[i]
      show(f[1], int(f[3]), (f[1] == "dlstatus" ? "downloading: " : "") msg)
      next
    }
    {
      if (tty && shown) { printf "\n" > "/dev/stderr"; shown = 0 }
      print; fflush()
    }
    END { if (tty && shown) printf "\n" > "/dev/stderr" }
  '
}
