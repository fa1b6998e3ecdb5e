#!/usr/bin/env bash
# Install the Debian 12 (bookworm) packages that appedit_viz needs to
#  - create a venv and `pip install PyQt6 vtk pyvista pyvistaqt pytest-qt pytest-xvfb`
#    (all of them ship manylinux wheels: no compiler or -dev packages needed), and
#  - show a real PyQt6 window (QT_QPA_PLATFORM=xcb) embedding pyvistaqt.QtInteractor
#    under Xvfb, plus pv.Plotter(off_screen=True), both rendered by Mesa (llvmpipe).
# Runs as root, non-interactive, idempotent: when every package is already
# installed it only runs `dpkg-query` and exits (~1 s), without `apt-get update`.
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive

PACKAGES=(
  # Python: venv + ensurepip (Debian splits venv out of python3)
  python3 python3-venv
  # Virtual X server; xvfb-run needs xauth
  xvfb xauth
  # Qt 6 xcb platform plugin (libqxcb.so / libQt6XcbQpa.so.6) direct deps
  libx11-6 libx11-xcb1 libxcb1 libxcb-cursor0 libxcb-glx0 libxcb-icccm4
  libxcb-image0 libxcb-keysyms1 libxcb-randr0 libxcb-render0 libxcb-render-util0
  libxcb-shape0 libxcb-shm0 libxcb-sync1 libxcb-util1 libxcb-xfixes0 libxcb-xkb1
  libxkbcommon0 libxkbcommon-x11-0
  # Qt Core/Gui: glib event loop, D-Bus, fonts
  libglib2.0-0 libdbus-1-3 libfontconfig1 libfreetype6 fonts-dejavu-core
  # OpenGL through libglvnd + Mesa software rendering (llvmpipe): GLX for Qt's
  # xcb-glx integration and VTK under X; EGL for Qt's xcb-egl integration and
  # VTK's vtkEGLRenderWindow (off_screen=True with no DISPLAY). VTK dlopen()s them.
  libgl1 libglx0 libglx-mesa0 libegl1 libegl-mesa0 libgl1-mesa-dri
)

missing=()
for pkg in "${PACKAGES[@]}"; do
  # `dpkg -s` exits 0 also for removed-but-config-files packages: check the status.
  if ! dpkg-query -W -f='${db:Status-Status}' "$pkg" 2>/dev/null | grep -qx installed; then
    missing+=("$pkg")
  fi
done

if [ "${#missing[@]}" -eq 0 ]; then
  echo "system-deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

echo "system-deps: installing ${missing[*]}"
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "system-deps: done"
