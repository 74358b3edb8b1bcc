# End-to-end figures (tests/bench/launch.sh runs them): the whole stack through metawall-launch
# on paper-3x3 with a data set of the Visible Human's size, foveated against --mode fullres.
foreach(t metawall-launch metawall-prep metawall-stated metawall-renderd metawall-compositord
          metawall-handheld)
  if(TARGET ${t})
    add_dependencies(metawall_bench ${t})
  endif()
endforeach()
