// The EGL context: what this machine gives (llvmpipe through Mesa's surfaceless platform in CI)
// and the errors for device names that cannot work.
#include <gtest/gtest.h>

#include "render_fixture.h"

namespace metawall::render {
namespace {

TEST(GlContext, AutoMakesAnOpenGl45CoreContext) {
  GlContext* context = testing::sharedContext();
  ASSERT_NE(context, nullptr);
  EXPECT_NE(context->description().find("4.5"), std::string::npos) << context->description();
  EXPECT_TRUE(context->platform() == "surfaceless" || context->platform().starts_with("device:"))
      << context->platform();
}

TEST(GlContext, RejectsAnUnknownDeviceName) {
  auto made = GlContext::create({"gpu0"});
  ASSERT_FALSE(made.ok());
  EXPECT_NE(made.error().message().find("want auto, surfaceless or device:N"), std::string::npos)
      << made.error().message();
  made = GlContext::create({"device:x1"});
  ASSERT_FALSE(made.ok());
}

TEST(GlContext, RejectsADeviceIndexThatDoesNotExist) {
  auto made = GlContext::create({"device:999"});
  ASSERT_FALSE(made.ok());
  EXPECT_NE(made.error().message().find("EGL device 999"), std::string::npos)
      << made.error().message();
  // The shared context stays usable after failed attempts.
  ASSERT_NE(testing::sharedContext(), nullptr);
  EXPECT_TRUE(testing::sharedContext()->makeCurrent().ok());
}

}  // namespace
}  // namespace metawall::render
