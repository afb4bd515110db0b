# query: search and relational queries over the graph store, HTTP server.
# Reads the graph only; never links slam. No sources yet (see the query issue);
# an interface target keeps the dependency direction in place for the CLI.
add_library(mcoo_query INTERFACE)
target_link_libraries(mcoo_query INTERFACE mcoo_graph)
