# Benchmarks (optional: -DMCOO_BUILD_BENCH=ON). FAISS is used
# here only, for comparison; the map itself uses hnswlib and FLANN.
find_package(OpenMP REQUIRED)
find_package(faiss REQUIRED)

add_executable(store_bench store_bench.cc)
target_include_directories(store_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(store_bench PRIVATE mcoo_graph)
target_compile_options(store_bench PRIVATE ${MCOO_WARNINGS})

add_executable(knn_bench knn_bench.cc)
target_include_directories(knn_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(knn_bench PRIVATE mcoo_graph faiss OpenMP::OpenMP_CXX)
target_compile_options(knn_bench PRIVATE ${MCOO_WARNINGS})

add_executable(query_bench query_bench.cc)
target_include_directories(query_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(query_bench PRIVATE mcoo_query Threads::Threads)
target_compile_options(query_bench PRIVATE ${MCOO_WARNINGS})

# Object landmarks on the rendered synthetic stream (shares the stream and
# the scoring with tests/objects).
add_executable(object_bench object_bench.cc)
target_include_directories(object_bench PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(object_bench PRIVATE mcoo_slam)
target_compile_options(object_bench PRIVATE ${MCOO_WARNINGS})

# The ORB front end per camera image (thread CPU time).
add_executable(feature_bench feature_bench.cc)
target_include_directories(feature_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(feature_bench PRIVATE mcoo_slam)
target_compile_options(feature_bench PRIVATE ${MCOO_WARNINGS})
