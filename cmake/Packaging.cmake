# The Debian package of metawall (make package: cpack -G DEB in the build tree), made from the
# install rules of the top CMakeLists: whatever `cmake --install` puts under a prefix, the package
# puts under /usr. Version 0.1.0-1: the project's version and a first Debian revision, so that
# the package's changelog is changelog.Debian.gz as deploy/debian/changelog says.
# cpack installs through the build tree's preinstall target, which by default builds every target
# first (the tests as well, and outside the build lock that CI and make hold): make package builds
# first instead, and cpack only installs what is built.
set(CMAKE_SKIP_INSTALL_ALL_DEPENDENCY ON)
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME metawall)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR "the metawall authors")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
# A package of the whole tree's install rules, not of one component each.
set(CPACK_DEB_COMPONENT_INSTALL OFF)
set(CPACK_PACKAGE_DIRECTORY ${CMAKE_BINARY_DIR}/package)

set(CPACK_DEBIAN_PACKAGE_NAME metawall)
set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# The project names no maintainer address: example.org stands in (lintian wants a routable domain);
# a site that builds its own package says who answers for it.
set(METAWALL_DEB_MAINTAINER "metawall authors <metawall@example.org>" CACHE STRING
    "Maintainer: field of the Debian package (make package)")
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${METAWALL_DEB_MAINTAINER}")
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# The libraries the programs link, as dpkg-shlibdeps finds them (dpkg-dev).
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# plot_frames.py (metawall-launch's frames.png) runs on python3 with matplotlib; without them the
# launcher only skips that picture.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "python3, python3-matplotlib")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "systemd, udev")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "daemons and tools driving a tiled display wall")
# The extended description; CPack puts the summary above it and indents it as control files want.
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION
  "metawall renders a large triangle mesh on a wall of tiled displays driven by a
cluster: a state server takes the viewers' gaze from handhelds and USB
pointers, render daemons draw their partition of the data set and compositors
assemble the tiles, meet at a swap barrier and scan them out.
.
This package holds the daemons (metawall-stated, metawall-renderd,
metawall-compositord), the tools (metawall-prep, metawall-launch, metawall-ctl,
metawall-handheld), systemd units and a udev rule as packaged defaults, example
walls and man pages.")
# postinst: the group of the USB pointers (systemd-sysusers), then systemd and udev read the new
# units and rule; postrm: systemd forgets the units. Both do so only where systemd runs.
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
  ${PROJECT_SOURCE_DIR}/deploy/debian/postinst ${PROJECT_SOURCE_DIR}/deploy/debian/postrm)
# Maintainer scripts 0755, control files 0644, whatever the source tree's modes (lintian checks).
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)

include(CPack)
