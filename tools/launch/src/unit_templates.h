// The unit files of deploy/systemd/*.in, embedded at build time so that the installed
// metawall-launch needs no source tree. Placeholders are @NAME@ (see systemd_units.cpp).
#pragma once

namespace metawall::launch {

extern const char* const kStatedUnitTemplate;
extern const char* const kRenderdUnitTemplate;
extern const char* const kCompositordUnitTemplate;
extern const char* const kBridgeUnitTemplate;
extern const char* const kWebdUnitTemplate;
extern const char* const kTargetTemplate;
extern const char* const kUdevRuleTemplate;

}  // namespace metawall::launch
