# libs/pacing: frame pacing of the Metabuffer emulation (docs/ARCHITECTURE.md data flow steps 2, 7
# and 8): the master's grant window and swap barrier, and every compositor's frame assembly with
# deadlines. Pure state machines on frame numbers and times passed in; no pixels, clocks or
# sockets. Links proto only (the fragments it holds).
add_library(metawall_pacing STATIC src/frame_pacing.cpp src/start_pacer.cpp)
target_include_directories(metawall_pacing PUBLIC include)
target_link_libraries(metawall_pacing PUBLIC metawall_proto)
