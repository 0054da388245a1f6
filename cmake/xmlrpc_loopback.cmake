# LD_PRELOAD library that binds roscpp's XML-RPC server to loopback when ROS_IP / ROS_HOSTNAME
# ask for it (xmlrpcpp ignores them; see src/xmlrpc_loopback/xmlrpc_loopback.c). Only libc:
# preloaded by env.sh into every process of a shell, it must not pull in ROS libraries.
add_library(vs_grasping_xmlrpc_loopback SHARED src/xmlrpc_loopback/xmlrpc_loopback.c)
set_target_properties(vs_grasping_xmlrpc_loopback PROPERTIES C_STANDARD 99)
install(TARGETS vs_grasping_xmlrpc_loopback
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
