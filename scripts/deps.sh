# Sourced by scripts/test and scripts/demo: installs the Debian packages metapref's build needs.
# As root it runs apt-get; otherwise it prints the exact command and exits non-zero.
metapref_need_packages() {
  local missing=()
  local p
  for p in "$@"; do
    # Node.js may come from another apt source (e.g. NodeSource's nodejs, which carries npm and
    # conflicts with Debian's npm package): a working command counts as installed.
    case "$p" in
      nodejs) command -v node >/dev/null 2>&1 && continue ;;
      npm) command -v npm >/dev/null 2>&1 && continue ;;
    esac
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  if [ "$(id -u)" = 0 ]; then
    echo "metapref: installing missing Debian packages: ${missing[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null ||
      { echo "metapref: apt-get install failed for: ${missing[*]}" >&2; exit 1; }
  else
    echo "metapref: missing Debian packages; run:" >&2
    echo "  sudo apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
}
METAPREF_BUILD_PACKAGES=(cmake make ninja-build g++ clang libclang-rt-14-dev libeigen3-dev catch2 libbenchmark-dev libcli11-dev nlohmann-json3-dev libcpp-httplib-dev pkg-config chromium fonts-dejavu-core nodejs npm tmux)
