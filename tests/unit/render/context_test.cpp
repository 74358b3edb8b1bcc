// The EGL context: what this machine gives (llvmpipe through Mesa's surfaceless platform in CI)
// and the errors for device names that cannot work.
#include <fstream>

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
  EXPECT_NE(made.error().message().find("want auto, gpu, surfaceless or device:N"),
            std::string::npos)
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

TEST(GlContext, SaysWhatItRunsOn) {
  GlContext* context = testing::sharedContext();
  ASSERT_NE(context, nullptr);
  const ContextInfo& info = context->info();
  EXPECT_FALSE(info.egl_vendor.empty());
  EXPECT_NE(info.gl_version.find("4.5"), std::string::npos) << info.gl_version;
  const std::string summary = context->summary();
  EXPECT_NE(summary.find("GL_RENDERER '" + info.gl_renderer + "'"), std::string::npos) << summary;
  EXPECT_NE(summary.find("EGL " + context->platform()), std::string::npos) << summary;
  // llvmpipe is software whatever its EGL device says.
  if (info.gl_renderer.find("llvmpipe") != std::string::npos) {
    EXPECT_TRUE(info.software);
    EXPECT_NE(summary.find("(software)"), std::string::npos) << summary;
  }
}

TEST(GlContext, GpuIsRefusedWhereOnlyTheSoftwareRendererIs) {
  if (!gpuDeviceNodes().empty()) GTEST_SKIP() << "this machine has GPU device nodes";
  auto made = GlContext::create({"gpu"});
  ASSERT_FALSE(made.ok()) << (*made)->summary();
  EXPECT_NE(made.error().message().find("no GPU: only Mesa's software renderer"), std::string::npos)
      << made.error().message();
  ASSERT_NE(testing::sharedContext(), nullptr);
  EXPECT_TRUE(testing::sharedContext()->makeCurrent().ok());
}

TEST(GlContext, FindsTheGpuDeviceNodes) {
  const auto dev = std::filesystem::path(::testing::TempDir()) / "gpu_nodes_dev";
  std::filesystem::remove_all(dev);
  std::filesystem::create_directories(dev / "dri");
  for (const char* name : {"dri/renderD128", "dri/card0", "nvidia0", "nvidiactl", "null"})
    std::ofstream(dev / name).put('\0');
  EXPECT_EQ(gpuDeviceNodes(dev),
            (std::vector<std::string>{(dev / "dri/renderD128").string(), (dev / "nvidia0").string(),
                                      (dev / "nvidiactl").string()}));
  EXPECT_TRUE(gpuDeviceNodes(dev / "missing").empty());
  std::filesystem::remove_all(dev);
}

}  // namespace
}  // namespace metawall::render
