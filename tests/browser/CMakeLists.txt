# The web handheld in a real browser (web_handheld_test.py): Debian's chromium, headless, driven
# through chromedriver and selenium in Debian's Python (hence /usr/bin/python3), against real
# metawall-stated and metawall-webd processes on 127.0.0.1. Screenshots of the pages land in
# build/test-artifacts/browser/. live runs metawall-launch --live under an Xvfb of its own and
# reads its window back with python3-xlib; live-viewers the same with two phones on a wall of
# max_viewers 2, a gaze marker each. The 1,000-move latency figure is tests/bench/web.sh's.
find_program(METAWALL_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT METAWALL_SYSTEM_PYTHON3)
  set(METAWALL_SYSTEM_PYTHON3 /usr/bin/python3)
endif()
foreach(case drag handles wrong-token phones live live-viewers)
  add_test(NAME browser.${case}
           COMMAND ${METAWALL_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/web_handheld_test.py
                   --bin-dir $<TARGET_FILE_DIR:metawall-webd>
                   --source-dir ${PROJECT_SOURCE_DIR}
                   --artifacts ${PROJECT_BINARY_DIR}/test-artifacts/browser ${case})
  # Chromium's processes want both cores: a browser test runs alone, so that neither it nor the
  # timing-minded tests beside it (restarts, deadlines) see a machine loaded twice over.
  set_tests_properties(browser.${case} PROPERTIES TIMEOUT 120 LABELS "integration;browser"
                       RUN_SERIAL TRUE)
endforeach()
