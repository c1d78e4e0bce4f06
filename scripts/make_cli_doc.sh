#!/usr/bin/env bash
# Writes docs/cli.md from the --help output of den and of each of its commands, found in each help's
# "Subcommands:" list (a new command appears without a change here).
#   scripts/make_cli_doc.sh [DEN [OUT]]            DEN: the program (default build/den-core), OUT: docs/cli.md
#   scripts/make_cli_doc.sh --check DEN DOC OUT    writes OUT, then fails with a diff where it differs from DOC
# The CTest CliDocMatchesHelp runs the second form; after changing a help text, run the first.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
check=""
if [[ "${1:-}" == "--check" ]]; then
  check="${3:?--check DEN DOC OUT}"
  den="${2:?--check DEN DOC OUT}"
  out="${4:?--check DEN DOC OUT}"
else
  den="${1:-$root/build/den-core}"
  out="${2:-$root/docs/cli.md}"
fi
[[ -x "$den" ]] || { echo "make_cli_doc.sh: $den is not an executable (build the den_cli target)" >&2; exit 2; }

# The names listed under "Subcommands:" in a help text, one a line.
subcommands() {
  awk '/^Subcommands:/ { on = 1; next } on && /^  [^ ]/ { print $1; next } on && /^$/ { on = 0 }'
}

# One section per command, then its subcommands' sections, depth first in the help's order.
section() {
  local help
  help="$("$den" "$@" --help)"
  printf '\n## den%s\n\n```text\n%s\n```\n' "${*:+ $*}" "$help"
  local sub
  for sub in $(printf '%s\n' "$help" | subcommands); do
    section "$@" "$sub"
  done
}

{
  printf '# The den command line\n\n'
  printf '%s\n' "Every command's \`--help\`, as the program prints it: what each flag does and its default, which is the" \
    "library's (the Options structs'). Commands that report a result take \`--json\` and then print it as one JSON" \
    "line on stdout. This page is written by \`scripts/make_cli_doc.sh\`; the CTest \`CliDocMatchesHelp\` fails when" \
    "it differs from the program's help."
  section
} > "$out"

if [[ -n "$check" ]]; then
  diff -u "$check" "$out" || {
    echo "make_cli_doc.sh: $check differs from the program's help (above); run scripts/make_cli_doc.sh" >&2
    exit 1
  }
fi
